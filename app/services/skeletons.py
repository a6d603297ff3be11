"""Skeleton rows and the database encoding of motion arrays.

``motion_npz`` columns (takes and blends) hold ``np.savez_compressed`` bytes with

- ``rotations`` (F, J, 3) float64, local exponential maps (radians);
- ``translations`` (F, J, 3) float64, local translations (file units);
- ``frame_time`` () float64, seconds per frame;
- ``skeleton`` () unicode, the JSON hierarchy of :func:`skeleton_to_json` (offsets included).

so any machine can rebuild the :class:`~app.motion.skeleton.Motion` with
:func:`motion_from_npz`, without pickle.
"""

from __future__ import annotations

import hashlib
import io
import json
from typing import Any

import numpy as np
from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.motion.skeleton import Joint, Motion, Skeleton
from app.tables.skeletons import SkeletonRow

NPZ_KEYS = ("rotations", "translations", "frame_time", "skeleton")


def skeleton_to_json(skeleton: Skeleton) -> list[dict[str, Any]]:
    """``[{"name", "parent", "offset", "channels", "end_site"}, ...]`` in joint order."""
    return [
        {
            "name": j.name,
            "parent": j.parent,
            "offset": list(j.offset),
            "channels": list(j.channels),
            "end_site": list(j.end_site) if j.end_site is not None else None,
        }
        for j in skeleton.joints
    ]


def skeleton_from_json(joints: list[dict[str, Any]]) -> Skeleton:
    """Inverse of :func:`skeleton_to_json`."""
    return Skeleton(
        tuple(
            Joint(
                name=j["name"],
                parent=j["parent"],
                offset=tuple(j["offset"]),
                channels=tuple(j.get("channels", ())),
                end_site=tuple(j["end_site"]) if j.get("end_site") is not None else None,
            )
            for j in joints
        )
    )


def motion_to_npz(motion: Motion) -> bytes:
    """Compressed, pickle-free bytes of a motion (see the module docstring)."""
    buf = io.BytesIO()
    np.savez_compressed(
        buf,
        rotations=np.ascontiguousarray(motion.rotations, dtype=np.float64),
        translations=np.ascontiguousarray(motion.translations, dtype=np.float64),
        frame_time=np.float64(motion.frame_time),
        skeleton=np.array(json.dumps(skeleton_to_json(motion.skeleton))),
    )
    return buf.getvalue()


def motion_from_npz(data: bytes) -> Motion:
    """Rebuild the :class:`Motion` stored by :func:`motion_to_npz`."""
    with np.load(io.BytesIO(data), allow_pickle=False) as npz:
        missing = [k for k in NPZ_KEYS if k not in npz.files]
        if missing:
            raise ValueError(f"motion archive lacks {', '.join(missing)}")
        skeleton = skeleton_from_json(json.loads(str(npz["skeleton"])))
        return Motion(
            skeleton=skeleton,
            frame_time=float(npz["frame_time"]),
            rotations=npz["rotations"],
            translations=npz["translations"],
        )


def signature_hash(signature: str) -> str:
    return hashlib.sha256(signature.encode("utf-8")).hexdigest()


def get_or_create_skeleton(session: Session, skeleton: Skeleton) -> SkeletonRow:
    """The row for ``skeleton.signature()``, created (and flushed) on first sight.

    Safe under concurrent uploads: when another transaction inserted the same layout first,
    the session is rolled back and the winner's row returned, so call this before adding
    other rows in the same transaction.
    """
    signature = skeleton.signature()
    key = signature_hash(signature)
    row = session.scalar(select(SkeletonRow).where(SkeletonRow.signature_hash == key))
    if row is not None:
        return row
    row = SkeletonRow(
        signature=signature,
        signature_hash=key,
        n_joints=skeleton.n_joints,
        joints=skeleton_to_json(skeleton),
        channels=[list(j.channels) for j in skeleton.joints],
    )
    session.add(row)
    try:
        session.flush()
    except IntegrityError:
        session.rollback()
        row = session.scalar(select(SkeletonRow).where(SkeletonRow.signature_hash == key))
        if row is None:  # pragma: no cover - the conflicting row vanished
            raise
    return row
