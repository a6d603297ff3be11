"""Takes: upload (parse, keep the original bytes), list, read, motion and BVH."""

from __future__ import annotations

import hashlib
from pathlib import PurePath

from sqlalchemy import func, or_, select
from sqlalchemy.orm import Session

from app import access
from app.errors import InvalidInput, NotFound, PayloadTooLarge
from app.motion import bvh
from app.motion.skeleton import Motion
from app.services.skeletons import get_or_create_skeleton, motion_from_npz, motion_to_npz
from app.tables.takes import TAKE_SOURCES, Take
from app.tables.users import User

MAX_NAME_CHARS = 255


LIKE_ESCAPE = "\\"


def escape_like(text: str) -> str:
    """``text`` as a literal inside a LIKE pattern (``%``, ``_`` and the escape itself
    escaped with ``LIKE_ESCAPE``), so ``q=%`` matches a percent sign, not everything."""
    return (
        text.replace(LIKE_ESCAPE, LIKE_ESCAPE * 2)
        .replace("%", LIKE_ESCAPE + "%")
        .replace("_", LIKE_ESCAPE + "_")
    )


def decode_bvh_bytes(data: bytes) -> str:
    """BVH bytes as text: UTF-8 (with or without a byte-order mark), else Latin-1."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return data.decode("latin-1")


def _default_name(filename: str | None) -> str:
    if filename:
        stem = PurePath(filename.replace("\\", "/")).stem.strip()
        if stem:
            return stem[:MAX_NAME_CHARS]
    return "take"


def _new_take(
    session: Session,
    motion: Motion,
    original: bytes,
    *,
    name: str,
    performer: str,
    description: str,
    source: str,
    created_by_id: int | None,
) -> Take:
    if source not in TAKE_SOURCES:
        raise InvalidInput(f"source must be one of {', '.join(TAKE_SOURCES)}, got {source!r}")
    skeleton = get_or_create_skeleton(session, motion.skeleton)
    take = Take(
        name=name[:MAX_NAME_CHARS],
        performer=performer[:MAX_NAME_CHARS],
        description=description,
        fps=motion.fps,
        frame_time=motion.frame_time,
        n_frames=motion.n_frames,
        skeleton_id=skeleton.id,
        source=source,
        original_bvh=original,
        motion_npz=motion_to_npz(motion),
        content_hash=hashlib.sha256(original).hexdigest(),
        created_by_id=created_by_id,
    )
    session.add(take)
    session.flush()
    return take


def create_take(
    session: Session,
    data: bytes,
    *,
    filename: str | None = None,
    name: str | None = None,
    performer: str = "",
    description: str = "",
    source: str = "upload",
    created_by_id: int | None = None,
    max_bytes: int | None = None,
    max_frames: int | None = None,
    max_joints: int | None = bvh.DEFAULT_MAX_JOINTS,
    max_frame_joints: int | None = bvh.DEFAULT_MAX_FRAME_JOINTS,
    fps_range: tuple[float, float] | None = None,
) -> Take:
    """Parse an uploaded BVH file and store it (original bytes kept byte-for-byte); commits.

    Raises
    ------
    PayloadTooLarge
        ``data`` is longer than ``max_bytes``.
    app.motion.errors.BVHError
        The file is not valid BVH (the message names the line), or it is beyond a limit
        (``max_frames``, ``max_joints``, ``max_frame_joints``, a frame rate outside
        ``fps_range``; see :func:`app.motion.bvh.parse`). Nothing is written.
    """
    motion = parse_take_bytes(
        data,
        max_bytes=max_bytes,
        max_frames=max_frames,
        max_joints=max_joints,
        max_frame_joints=max_frame_joints,
        fps_range=fps_range,
    )
    take = add_parsed_take(
        session,
        motion,
        data,
        filename=filename,
        name=name,
        performer=performer,
        description=description,
        source=source,
        created_by_id=created_by_id,
    )
    session.commit()
    return take


def parse_take_bytes(
    data: bytes,
    *,
    max_bytes: int | None = None,
    max_frames: int | None = None,
    max_joints: int | None = bvh.DEFAULT_MAX_JOINTS,
    max_frame_joints: int | None = bvh.DEFAULT_MAX_FRAME_JOINTS,
    fps_range: tuple[float, float] | None = None,
) -> Motion:
    """The motion of an uploaded file's bytes, under the upload limits (the checks of
    :func:`create_take`, which raises what this raises)."""
    if max_bytes is not None and len(data) > max_bytes:
        raise PayloadTooLarge(f"the file has {len(data)} bytes; the limit is {max_bytes}")
    if not data.strip():
        raise InvalidInput("the file is empty", code="invalid_motion")
    return bvh.parse(
        decode_bvh_bytes(data),
        max_bytes=max_bytes,
        max_frames=max_frames,
        max_joints=max_joints,
        max_frame_joints=max_frame_joints,
        fps_range=fps_range,
    )


def add_parsed_take(
    session: Session,
    motion: Motion,
    data: bytes,
    *,
    filename: str | None = None,
    name: str | None = None,
    performer: str = "",
    description: str = "",
    source: str = "upload",
    created_by_id: int | None = None,
) -> Take:
    """Store ``motion`` parsed from the file bytes ``data`` (:func:`parse_take_bytes`) as a
    take, named as :func:`create_take` names it; adds and flushes, the caller commits (a
    library import commits a batch of files at once)."""
    return _new_take(
        session,
        motion,
        data,
        name=(name or "").strip() or _default_name(filename),
        performer=performer.strip(),
        description=description,
        source=source,
        created_by_id=created_by_id,
    )


def add_take_from_motion(
    session: Session,
    motion: Motion,
    *,
    name: str,
    performer: str = "",
    description: str = "",
    source: str = "transfer",
    created_by_id: int | None = None,
) -> Take:
    """Store a generated motion as a take (its BVH text is ``bvh.dumps(motion)``).

    Adds and flushes; the caller's use case commits.
    """
    original = bvh.dumps(motion).encode("utf-8")
    return _new_take(
        session,
        motion,
        original,
        name=name,
        performer=performer,
        description=description,
        source=source,
        created_by_id=created_by_id,
    )


def get_take(session: Session, take_id: int) -> Take:
    take = session.get(Take, take_id)
    if take is None:
        raise NotFound(f"take {take_id} does not exist")
    return take


def get_readable_take(session: Session, take_id: int, user: User) -> Take:
    """The take, if ``user`` may read it (:func:`app.access.can_read_take`); :class:`NotFound`
    otherwise, also for another client's take (its existence is not revealed)."""
    take = session.get(Take, take_id)
    access.require(
        take is not None and access.can_read_take(session, user, take),
        f"take {take_id} does not exist",
    )
    return take


def list_takes(
    session: Session,
    *,
    skeleton_id: int | None = None,
    performer: str | None = None,
    source: str | None = None,
    q: str | None = None,
    limit: int = 50,
    offset: int = 0,
    user: User,
) -> tuple[list[Take], int]:
    """Takes filtered by skeleton, performer (exact), source and ``q`` (a substring of the
    name, performer or description, case-insensitive), newest id last; only those ``user``
    may read (:func:`app.access.take_filter`)."""
    query = select(Take).where(access.take_filter(user))
    if skeleton_id is not None:
        query = query.where(Take.skeleton_id == skeleton_id)
    if performer is not None:
        query = query.where(Take.performer == performer)
    if source is not None:
        query = query.where(Take.source == source)
    if q:
        pattern = f"%{escape_like(q.lower())}%"
        query = query.where(
            or_(
                func.lower(Take.name).like(pattern, escape=LIKE_ESCAPE),
                func.lower(Take.performer).like(pattern, escape=LIKE_ESCAPE),
                func.lower(Take.description).like(pattern, escape=LIKE_ESCAPE),
            )
        )
    total = session.scalar(select(func.count()).select_from(query.subquery())) or 0
    items = session.scalars(query.order_by(Take.id).limit(limit).offset(offset)).all()
    return list(items), int(total)


def load_take_motion(
    session: Session, take_id: int, *, start: int | None = None, end: int | None = None
) -> Motion:
    """The take's parsed motion, decoded from the database; frames ``[start, end)`` of it
    when either is given (``end`` is clipped to the take). No access check (tasks, the
    pipeline): a request reads through :func:`load_readable_take_motion`."""
    return _frames(get_take(session, take_id), start, end)


def load_readable_take_motion(
    session: Session,
    take_id: int,
    *,
    user: User,
    start: int | None = None,
    end: int | None = None,
) -> Motion:
    """:func:`load_take_motion` of a take ``user`` may read (else :class:`NotFound`)."""
    return _frames(get_readable_take(session, take_id, user), start, end)


def _frames(take: Take, start: int | None, end: int | None) -> Motion:
    motion = motion_from_npz(take.motion_npz)
    if start is None and end is None:
        return motion
    s = start or 0
    e = motion.n_frames if end is None else min(end, motion.n_frames)
    if not 0 <= s < e:
        raise InvalidInput(f"frame range [{s}, {e}) is empty for the {motion.n_frames}-frame take")
    return motion.slice(s, e)


def get_take_bvh(session: Session, take_id: int, *, user: User) -> tuple[str, bytes]:
    """``(file name, original bytes)`` of a take ``user`` may read."""
    take = get_readable_take(session, take_id, user)
    return f"{_safe_filename(take.name) or f'take-{take.id}'}.bvh", take.original_bvh


def _safe_filename(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)[:100]
