"""Gait cycles of a take offered as fragments, and accepting them.

Suggestions come from :func:`app.motion.gait.find_gait_cycles` on the take's motion.
Accepted suggestions become fragments through :func:`app.services.fragments.create_fragments`
(one commit, each with its machine estimate). Policy: a cycle may overlap any existing
fragment (a take can hold the whole walk and its strides), but a fragment with the same
range and action as one the take already has is refused (409, nothing written), so
accepting twice does not duplicate.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.errors import Conflict, InvalidInput
from app.motion.errors import MotionError
from app.motion.gait import GaitCycle, find_gait_cycles
from app.services.fragments import create_fragments
from app.services.skeletons import motion_from_npz
from app.services.takes import get_take
from app.tables.fragments import Fragment
from app.tables.takes import Take

#: Locomotion words looked for in a take's name (longest first), for the suggested action.
GAIT_WORDS = ("walk-back", "walk-left", "walk-right", "walk", "run", "dash", "jog", "march")
DEFAULT_GAIT_WORD = "walk"


def _cycles(
    take: Take, *, unit: str, foot: str, min_duration: float | None,
    max_duration: float | None,
) -> list[GaitCycle]:
    try:
        return find_gait_cycles(
            motion_from_npz(take.motion_npz),
            unit=unit,
            foot=None if foot == "auto" else foot,
            min_duration=min_duration,
            max_duration=max_duration,
        )
    except MotionError as exc:
        raise InvalidInput(str(exc)) from None


def _base_action(take: Take, fragments: Sequence[Fragment], cycle: GaitCycle) -> str:
    """The action of the existing fragment overlapping the cycle most (unless it is itself a
    cycle), else the locomotion word in the take's name, else ``walk``."""
    best, overlap = None, 0
    for f in fragments:
        n = min(f.end, cycle.end) - max(f.start, cycle.start)
        if n > overlap and not f.action.endswith(("-stride", "-step")):
            best, overlap = f.action, n
    if best is not None:
        return best
    name = take.name.lower()
    for word in GAIT_WORDS:
        if re.search(rf"(?<![a-z]){re.escape(word)}(?![a-z-])", name):
            return word
    return DEFAULT_GAIT_WORD


def _take_fragments(session: Session, take_id: int) -> list[Fragment]:
    return list(session.scalars(select(Fragment).where(Fragment.take_id == take_id)))


def suggest_fragments(
    session: Session,
    take_id: int,
    *,
    unit: str = "stride",
    foot: str = "auto",
    min_duration: float | None = None,
    max_duration: float | None = None,
) -> dict[str, Any]:
    """Gait cycles of a take as suggested fragments (``SuggestedFragmentList``)."""
    take = get_take(session, take_id)
    cycles = _cycles(take, unit=unit, foot=foot, min_duration=min_duration,
                     max_duration=max_duration)
    fragments = _take_fragments(session, take.id)
    items = [
        {
            "start": c.start,
            "end": c.end,
            "n_frames": c.n_frames,
            "duration": round(c.n_frames * take.frame_time, 4),
            "foot": c.foot,
            "confidence": c.confidence,
            "action_suggestion": f"{_base_action(take, fragments, c)}-{unit}",
        }
        for c in cycles
    ]
    return {"take_id": take.id, "unit": unit, "foot": foot, "items": items, "total": len(items)}


def create_fragments_from_suggestions(
    session: Session,
    take_id: int,
    *,
    action: str,
    unit: str = "stride",
    foot: str = "auto",
    min_duration: float | None = None,
    max_duration: float | None = None,
    ranges: Sequence[tuple[int, int]] | None = None,
) -> list[Fragment]:
    """Accept suggested cycles (``ranges``, each one of the suggestions; None: all) as
    fragments named ``action``, in one commit."""
    take = get_take(session, take_id)
    if not action.strip():
        raise InvalidInput("action must not be empty")
    suggested = [(c.start, c.end) for c in _cycles(
        take, unit=unit, foot=foot, min_duration=min_duration, max_duration=max_duration)]
    if ranges is None:
        if not suggested:
            raise InvalidInput(f"take {take.id} has no {unit} to suggest", code="no_gait_cycles")
        ranges = suggested
    ranges = [(int(s), int(e)) for s, e in ranges]
    if len(set(ranges)) != len(ranges):
        raise InvalidInput("a frame range is given twice")
    known = set(suggested)
    unknown = [r for r in ranges if r not in known]
    if unknown:
        s, e = unknown[0]
        raise InvalidInput(
            f"[{s}, {e}) is not a suggested {unit} of take {take.id} with these options "
            f"({len(unknown)} of {len(ranges)} ranges are not)",
            code="not_a_suggestion",
        )
    existing = {(f.start, f.end, f.action) for f in _take_fragments(session, take.id)}
    name = action.strip()
    dupes = [(s, e) for s, e in ranges if (s, e, name) in existing]
    if dupes:
        s, e = dupes[0]
        raise Conflict(
            f"take {take.id} already has fragment [{s}, {e}) named {name!r} "
            f"({len(dupes)} of the {len(ranges)} ranges exist); nothing was created",
            code="fragment_exists",
        )
    return create_fragments(session, take.id, action=name, ranges=sorted(ranges))
