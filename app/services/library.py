"""Importing a library: every BVH file below a directory becomes a take.

:func:`import_library` is the one implementation, run in-process by ``motionstyle import DIR``
and by the ``library.import`` job that ``POST /library/imports`` queues
(:func:`enqueue_library_import`, :func:`run_library_import`).

- The directory is walked in sorted order, one directory listing at a time (a generator);
  files are read, parsed and stored in batches of ``batch_files``, so memory holds one batch
  of motions whatever the size of the library.
- Each file is a take stored as an upload is (:func:`app.services.takes.parse_take_bytes` and
  :func:`~app.services.takes.add_parsed_take`: the upload limits, the skeleton grouping, the
  name from the file's stem). A file whose path gives an action (``action_regex``, a named
  group ``action``, searched in the path below the directory; or a CSV ``file,action``) also
  gets a whole-take fragment with that action and its machine Effort estimate, as the
  dataset import stores its fragments. An optional group ``performer`` names the performer.
- Every stored file is recorded in ``library_files`` (directory, relative path, size,
  SHA-256) in the batch's transaction, so a batch is stored whole or not at all, and a
  second run (or a run after a crash) skips the files already there. A file whose bytes
  changed since is imported again as a new take (``changed``).
- A file that cannot be read or parsed is listed with its error and skipped; it is not
  recorded, so a later run tries it again.
"""

from __future__ import annotations

import hashlib
import logging
import os
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import TYPE_CHECKING, Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.errors import AppError, Conflict, InvalidInput
from app.motion.errors import MotionError
from app.motion.skeleton import Motion
from app.schemas.library import (
    LibraryFailure,
    LibraryImportResult,
    SkeletonGroup,
)
from app.schemas.tasks import LibraryImportPayload
from app.services.estimates import estimate_motions, fitted_estimator, store_estimate_values
from app.services.jobs import enqueue_job, scoped_key
from app.services.library_actions import ActionRule
from app.services.skeletons import get_or_create_skeleton
from app.services.takes import add_parsed_take, parse_take_bytes
from app.settings import Settings
from app.tables import Fragment, Job, LibraryFile, SkeletonRow, Take

if TYPE_CHECKING:  # the protocol tasks are typed with
    from app.services.job_types import TaskContext

__all__ = [
    "BATCH_FILES",
    "IMPORT_TASK",
    "LISTED_MAX",
    "ActionRule",
    "count_bvh_files",
    "enqueue_library_import",
    "import_library",
    "iter_bvh_files",
    "parse_limits",
    "resolve_library_path",
    "run_library_import",
]

IMPORT_TASK = "library.import"
IMPORT_PRIORITY = 3
#: Files stored per transaction (and the most motions held at once).
BATCH_FILES = 50
#: A batch also ends once it holds this many file bytes.
BATCH_BYTES = 64 * 1024 * 1024
#: Entries kept in each list of the result (failures, files without an action).
LISTED_MAX = 1000
BVH_SUFFIX = ".bvh"

logger = logging.getLogger(__name__)

Progress = Callable[[int, int], Any]


# --------------------------------------------------------------------------- the files


def _is_bvh(entry: os.DirEntry[str], confine_to: Path | None) -> bool:
    if not entry.name.lower().endswith(BVH_SUFFIX):
        return False
    if entry.is_symlink() and confine_to is not None:
        target = Path(entry.path).resolve()
        return target.is_file() and target.is_relative_to(confine_to)
    return entry.is_file()


def iter_bvh_files(
    root: Path,
    on_error: Callable[[str, str], Any] | None = None,
    *,
    confine_to: Path | None = None,
) -> Iterator[str]:
    """Relative POSIX paths of every ``*.bvh`` file below ``root``, in sorted order (names
    sorted within each directory, depth first). Symbolic links to directories are not
    followed; links to files are, unless ``confine_to`` is given and the file lies outside
    it. A directory that cannot be listed is reported to ``on_error(path, error)``."""
    root = root.resolve()
    confine_to = None if confine_to is None else confine_to.resolve()

    def walk(rel: str) -> Iterator[str]:
        try:
            with os.scandir(root / rel if rel else root) as it:
                entries = sorted(it, key=lambda e: e.name)
        except OSError as exc:
            if on_error is not None:
                on_error(f"{rel or '.'}/", f"cannot list the directory: {exc.strerror or exc}")
            return
        for entry in entries:
            child = f"{rel}/{entry.name}" if rel else entry.name
            if entry.is_dir(follow_symlinks=False):
                yield from walk(child)
            elif _is_bvh(entry, confine_to):
                yield child

    yield from walk("")


def count_bvh_files(root: Path, *, confine_to: Path | None = None) -> int:
    """How many files :func:`iter_bvh_files` yields (a first pass, for the progress)."""
    return sum(1 for _ in iter_bvh_files(root, confine_to=confine_to))


def _key(*parts: str) -> str:
    return hashlib.sha256("\0".join(parts).encode("utf-8", "surrogateescape")).hexdigest()


# --------------------------------------------------------------------------- the import


def parse_limits(settings: Settings) -> dict[str, Any]:
    """The upload limits of ``settings`` as keyword arguments of ``parse_take_bytes``."""
    return {
        "max_bytes": settings.max_upload_bytes,
        "max_frames": settings.max_frames,
        "max_joints": settings.max_joints,
        "max_frame_joints": settings.max_frame_joints,
        "fps_range": (settings.min_fps, settings.max_fps),
    }


@dataclass
class _Parsed:
    rel: str
    data: bytes
    digest: str
    motion: Motion
    action: str | None
    performer: str
    replaces: LibraryFile | None


@dataclass
class _Run:
    """The counts of one run (failures listed up to ``LISTED_MAX``)."""

    found: int = 0
    imported: int = 0
    changed: int = 0
    skipped: int = 0
    failed: int = 0
    failures: list[LibraryFailure] = field(default_factory=list)

    def fail(self, path: str, error: str) -> None:
        self.failed += 1
        if len(self.failures) < LISTED_MAX:
            self.failures.append(LibraryFailure(path=path, error=error))


@dataclass
class _Importer:
    session: Session
    root: Path
    rule: ActionRule
    confine_to: Path | None
    created_by_id: int | None
    limits: Mapping[str, Any]
    run: _Run
    estimator: Any = None

    def _read(self, rel: str, known: LibraryFile | None) -> _Parsed | None:
        """The file parsed, or None (skipped as already imported, or listed as failed)."""
        try:
            data = (self.root / rel).read_bytes()
        except OSError as exc:
            self.run.fail(rel, f"cannot read the file: {exc.strerror or exc}")
            return None
        digest = hashlib.sha256(data).hexdigest()
        if known is not None and known.size == len(data) and known.content_hash == digest:
            self.run.skipped += 1
            return None
        try:
            motion = parse_take_bytes(data, **self.limits)
        except (MotionError, AppError) as exc:
            self.run.fail(rel, getattr(exc, "detail", None) or str(exc))
            return None
        action, performer = self.rule.of(rel)
        return _Parsed(rel, data, digest, motion, action, performer, known)

    def batch(self, rels: list[str]) -> None:
        """Store one batch of files in one transaction (committed)."""
        keys = {rel: _key(str(self.root), rel) for rel in rels}
        known = {
            row.path_key: row
            for row in self.session.scalars(
                select(LibraryFile).where(LibraryFile.path_key.in_(list(keys.values())))
            )
        }
        parsed = [p for rel in rels if (p := self._read(rel, known.get(keys[rel]))) is not None]
        self.run.found += len(rels)
        if not parsed:
            self.session.rollback()  # end the read transaction
            return
        # skeletons first, committed on their own: get_or_create_skeleton may roll back
        # the session when a concurrent upload inserts the same layout
        for p in parsed:
            get_or_create_skeleton(self.session, p.motion.skeleton)
        self.session.commit()
        if self.estimator is None:
            self.estimator = fitted_estimator(self.session)
        fragments: list[tuple[Fragment, Motion]] = []
        for p in parsed:
            take = add_parsed_take(
                self.session, p.motion, p.data, filename=PurePosixPath(p.rel).name,
                performer=p.performer, description=f"imported from the library file {p.rel}",
                created_by_id=self.created_by_id,
            )
            if p.action is not None:
                frag = Fragment(take_id=take.id, start=0, end=p.motion.n_frames, action=p.action)
                self.session.add(frag)
                fragments.append((frag, p.motion))
            row = p.replaces or LibraryFile(
                path_key=keys[p.rel], root_key=_key(str(self.root)), root=str(self.root),
                path=p.rel,
            )
            row.size, row.content_hash = len(p.data), p.digest
            row.action, row.take_id = p.action, take.id
            self.session.add(row)
            self.run.imported += 1
            self.run.changed += p.replaces is not None
        self.session.flush()
        values = estimate_motions(
            self.session, [m for _, m in fragments], self.estimator, partial=True
        )
        store_estimate_values(self.session, [("fragment", f.id) for f, _ in fragments], values)
        self.session.commit()


def _batches(importer: _Importer, batch_files: int) -> Iterator[list[str]]:
    batch: list[str] = []
    size = 0
    files = iter_bvh_files(importer.root, importer.run.fail, confine_to=importer.confine_to)
    for rel in files:
        batch.append(rel)
        try:
            size += (importer.root / rel).stat().st_size
        except OSError:
            pass  # reported when it is read
        if len(batch) >= batch_files or size >= BATCH_BYTES:
            yield batch
            batch, size = [], 0
    if batch:
        yield batch


def import_library(
    session: Session,
    directory: Path,
    *,
    rule: ActionRule | None = None,
    created_by_id: int | None = None,
    limits: Mapping[str, Any] | None = None,
    batch_files: int = BATCH_FILES,
    progress: Progress | None = None,
    confine_to: Path | None = None,
) -> LibraryImportResult:
    """Import every BVH file below ``directory`` (see the module docstring); commits each
    batch. ``progress(done, total)`` is called before the first batch and after each
    committed one (``done`` counts imported, skipped and failed files); an exception it
    raises stops the run after that batch, which a later run resumes. With ``confine_to``
    (the API's library root) a symbolic link to a file outside it is not followed.

    Raises
    ------
    InvalidInput
        ``directory`` is not a directory (nothing is written).
    """
    root = directory.resolve()
    if not root.is_dir():
        raise InvalidInput(f"{directory} is not a directory", code="not_a_directory")
    if batch_files < 1:
        raise InvalidInput(f"batch_files must be at least 1, got {batch_files}")
    step = progress or (lambda done, total: None)
    total = count_bvh_files(root, confine_to=confine_to)
    importer = _Importer(
        session, root, rule or ActionRule(), confine_to, created_by_id, dict(limits or {}),
        _Run(),
    )
    step(0, total)
    for batch in _batches(importer, batch_files):
        importer.batch(batch)
        done = importer.run.found
        step(done, max(total, done))
    run = importer.run
    logger.info(
        "library %s: %d files, %d imported (%d changed), %d already imported, %d failed",
        root, run.found, run.imported, run.changed, run.skipped, run.failed,
    )
    result = _result(session, root, run)
    session.rollback()  # end the read transaction
    return result


def _result(session: Session, root: Path, run: _Run) -> LibraryImportResult:
    """The run's counts, and the directory's library as stored."""
    mine = LibraryFile.root_key == _key(str(root))
    skeletons = session.execute(
        select(SkeletonRow.id, func.count(LibraryFile.id), SkeletonRow.n_joints)
        .join(Take, Take.id == LibraryFile.take_id)
        .join(SkeletonRow, SkeletonRow.id == Take.skeleton_id)
        .where(mine)
        .group_by(SkeletonRow.id, SkeletonRow.n_joints)
        .order_by(SkeletonRow.id)
    ).all()
    actions = session.execute(
        select(LibraryFile.action, func.count(LibraryFile.id))
        .where(mine, LibraryFile.action.is_not(None))
        .group_by(LibraryFile.action)
        .order_by(LibraryFile.action)
    ).all()
    no_action = mine & LibraryFile.action.is_(None)
    unmatched = session.scalar(select(func.count(LibraryFile.id)).where(no_action)) or 0
    unmatched_files = session.scalars(
        select(LibraryFile.path).where(no_action).order_by(LibraryFile.path).limit(LISTED_MAX)
    ).all()
    return LibraryImportResult(
        directory=str(root),
        found=run.found,
        imported=run.imported,
        changed=run.changed,
        skipped=run.skipped,
        failed=run.failed,
        failures=run.failures,
        skeletons=[SkeletonGroup(skeleton_id=s, takes=n, n_joints=j) for s, n, j in skeletons],
        actions={a: n for a, n in actions},
        unmatched=int(unmatched),
        unmatched_files=list(unmatched_files),
        listed_max=LISTED_MAX,
    )


# --------------------------------------------------------------------------- the job


def resolve_library_path(library_root: Path | None, path: str, *, what: str) -> Path:
    """``path`` (relative to ``library_root``, or absolute) resolved, if it lies under the
    root. :class:`Conflict` when no root is configured, :class:`InvalidInput` when the path
    is outside it or does not exist."""
    if library_root is None:
        raise Conflict(
            "library imports through the API are off: set MOTIONSTYLE_LIBRARY_ROOT to the "
            "directory under which libraries may be imported",
            code="library_root_unset",
        )
    root = library_root.resolve()
    target = (root / path).resolve()
    if not target.is_relative_to(root):
        raise InvalidInput(
            f"the {what} {path!r} is outside the library root {root}",
            code="outside_library_root",
        )
    if not target.exists():
        raise InvalidInput(
            f"the {what} {path!r} does not exist under the library root {root}",
            code="not_found_under_library_root",
        )
    return target


def _payload_paths(
    library_root: Path | None, directory: str, actions_csv: str | None
) -> tuple[Path, Path | None]:
    folder = resolve_library_path(library_root, directory, what="directory")
    if not folder.is_dir():
        raise InvalidInput(f"the directory {directory!r} is not a directory",
                           code="not_a_directory")
    csv_path = None
    if actions_csv is not None:
        csv_path = resolve_library_path(library_root, actions_csv, what="actions CSV")
        if not csv_path.is_file():
            raise InvalidInput(f"the actions CSV {actions_csv!r} is not a file")
    return folder, csv_path


def enqueue_library_import(
    session: Session,
    *,
    library_root: Path | None,
    directory: str,
    action_regex: str | None = None,
    actions_csv: str | None = None,
    created_by_id: int | None,
    idempotency_key: str | None = None,
) -> Job:
    """Queue a ``library.import`` job (committed) after checking the directory (under the
    library root, a directory), the regex and the CSV; nothing is stored when one is bad.
    The job's ``result`` is a :class:`LibraryImportResult`."""
    folder, csv_path = _payload_paths(library_root, directory, actions_csv)
    ActionRule.build(action_regex=action_regex, actions_csv=csv_path)
    payload = LibraryImportPayload(
        directory=str(folder), action_regex=action_regex,
        actions_csv=None if csv_path is None else str(csv_path),
    )
    job = enqueue_job(
        session, IMPORT_TASK, payload, created_by_id=created_by_id, priority=IMPORT_PRIORITY,
        idempotency_key=scoped_key(IMPORT_TASK, created_by_id, idempotency_key),
    )
    session.commit()
    return job


def run_library_import(ctx: TaskContext, payload: LibraryImportPayload) -> dict[str, Any]:
    """Task ``library.import``: :func:`import_library` of the payload's directory (checked
    again under the worker's library root), committing batch by batch; a cancel request
    stops it between batches (the files stored so far stay; a new job resumes)."""
    folder, csv_path = _payload_paths(
        ctx.settings.library_root, payload.directory, payload.actions_csv
    )
    rule = ActionRule.build(action_regex=payload.action_regex, actions_csv=csv_path)

    def step(done: int, total: int) -> None:
        ctx.check_cancelled()
        ctx.progress(done / total if total else 1.0, f"{done} of {total} files")

    result = import_library(
        ctx.session, folder, rule=rule, created_by_id=ctx.created_by_id,
        limits=parse_limits(ctx.settings), batch_files=payload.batch_files, progress=step,
        confine_to=ctx.settings.library_root,
    )
    return result.model_dump()
