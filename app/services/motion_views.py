"""Motion of any labelling item (fragment or blend) for the viewer, and as BVH.

``motion_view(motion)`` builds the ``MotionView`` JSON of docs/api.md: the joint tree, world
joint positions (forward kinematics, file units, rounded) as one flat list, and, where the
legs can be found, the foot joints and per-frame foot contacts.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from sqlalchemy.orm import Session

from app import access
from app.errors import InvalidInput, NotFound
from app.motion import bvh, quality
from app.motion.ik import find_leg_chains
from app.motion.kinematics import forward_kinematics
from app.motion.skeleton import Motion
from app.services.fragments import load_fragment_motion
from app.services.skeletons import motion_from_npz
from app.tables.blends import Blend
from app.tables.users import User

POSITION_DECIMALS = 3
ITEM_TYPES = ("fragment", "blend")


def load_blend_motion(session: Session, blend_id: int) -> Motion:
    blend = session.get(Blend, blend_id)
    if blend is None:
        raise NotFound(f"blend {blend_id} does not exist")
    return motion_from_npz(blend.motion_npz)


def load_item_motion(session: Session, item_type: str, item_id: int) -> Motion:
    """The motion of a fragment (sliced from its take) or a blend (stored arrays)."""
    if item_type == "fragment":
        return load_fragment_motion(session, item_id)
    if item_type == "blend":
        return load_blend_motion(session, item_id)
    raise InvalidInput(f"item_type must be one of {', '.join(ITEM_TYPES)}, got {item_type!r}")


def load_readable_item_motion(
    session: Session, item_type: str, item_id: int, user: User
) -> Motion:
    """:func:`load_item_motion` for ``user``: :class:`NotFound` unless
    :func:`app.access.can_read_item` lets them read it (an expert: the queue handed it to
    them, or a shown anchor), as if the item did not exist."""
    access.require(
        access.can_read_item(session, user, item_type, item_id),
        f"{item_type} {item_id} does not exist",
    )
    return load_item_motion(session, item_type, item_id)


def item_bvh(session: Session, item_type: str, item_id: int, user: User) -> str:
    """BVH text of an item's motion (``bvh.dumps``)."""
    return bvh.dumps(load_readable_item_motion(session, item_type, item_id, user))


def foot_joints(motion: Motion) -> dict[str, int] | None:
    """``{"left": ankle index, "right": ankle index}`` when both legs are found."""
    legs = {leg.side: leg.ankle for leg in find_leg_chains(motion.skeleton)}
    if "L" in legs and "R" in legs:
        return {"left": int(legs["L"]), "right": int(legs["R"])}
    return None


def foot_contacts(motion: Motion, positions: np.ndarray, feet: dict[str, int]) -> dict[str, list]:
    """Per-frame contact flags (0/1) of each ankle: `app.motion.quality.detect_foot_contacts`,
    the detection the transfer's foot clean-up uses, on the ankles."""
    flags = quality.detect_foot_contacts(motion, positions, tuple(feet.values())).flags  # (F, 2)
    return {side: flags[:, k].astype(int).tolist() for k, side in enumerate(feet)}


def motion_view(motion: Motion, *, decimals: int = POSITION_DECIMALS) -> dict[str, Any]:
    """The compact viewer JSON: ``{fps, n_frames, n_joints, joints, positions, ...}``.

    ``positions`` is ``n_frames * n_joints * 3`` floats (world, file units), frame-major;
    ``foot_joints`` and ``contacts`` are present when both legs are recognised.
    """
    positions = forward_kinematics(motion)  # (F, J, 3)
    view: dict[str, Any] = {
        "fps": float(motion.fps),
        "n_frames": int(motion.n_frames),
        "n_joints": int(motion.n_joints),
        "joints": [{"name": j.name, "parent": int(j.parent)} for j in motion.skeleton.joints],
        "positions": np.round(positions, decimals).reshape(-1).tolist(),
    }
    feet = foot_joints(motion)
    if feet is not None:
        view["foot_joints"] = feet
        view["contacts"] = foot_contacts(motion, positions, feet)
    return view


def item_motion_view(
    session: Session, item_type: str, item_id: int, user: User
) -> dict[str, Any]:
    return motion_view(load_readable_item_motion(session, item_type, item_id, user))
