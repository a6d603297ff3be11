"""Gait cycles found from foot contacts: a take cut into strides or steps.

The paper's fragments are single content units (sec. 5); a walk take holds many of them.
Blending two whole walks with different step counts cannot keep them in phase, but
blending one stride with another can. This module finds the units.

Method
------
1. The legs are found by :func:`app.motion.ik.find_leg_chains`; the ankle of each leg is
   its foot. Contacts are :func:`app.motion.quality.detect_foot_contacts` on the ankles (the
   core's default thresholds, fractions of the figure scale), cleaned: gaps in a contact
   shorter than ``GAP_FILL_S`` are filled, contacts shorter than ``MIN_CONTACT_S`` dropped.
2. A **heel strike** is the first frame of a contact that follows a swing (a run of
   non-contact frames) of at least ``MIN_SWING_S``. A foot planted from the first frame
   has not struck.
3. A **stride** runs from a heel strike of one foot to its next strike, ``[start, end)``
   with ``end`` the next strike's frame, so one foot's strides tile the walk. It counts
   when the other foot strikes exactly once inside it (the feet alternate), its duration
   is within the bounds, and the body root moved horizontally by at least
   ``MIN_PROGRESS_FRACTION["stride"]`` of the figure scale (standing, shuffling and marking
   time make no progress). A **step** runs from a strike of one foot to the next strike,
   which must be of the other foot, with half that progress.
4. **Confidence** in [0, 1] is the product of three scores: *regularity*
   ``max(0, 1 - 2 |d / median(d) - 1|)`` of its duration ``d`` against the median of the
   take's cycles (1 for a lone cycle), *balance* ``max(0, 1 - 2 |phi - 0.5|)`` with
   ``phi`` where in the stride the other foot strikes (steps: 1), and *progress*
   ``min(1, progress / (2 * minimum))``.

Feet are ``"left"`` and ``"right"`` for legs found by name, ``"leg0"`` and ``"leg1"`` for
legs found from the skeleton's shape. A motion without two legs, without strikes or
without progress (a bow, a wave, standing) has no cycles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.motion.errors import MotionError
from app.motion.ik import find_leg_chains
from app.motion.kinematics import forward_kinematics
from app.motion.pose import body_root
from app.motion.quality import detect_foot_contacts, figure_scale
from app.motion.skeleton import Motion

__all__ = [
    "UNITS",
    "DEFAULT_DURATION_S",
    "MIN_PROGRESS_FRACTION",
    "GAP_FILL_S",
    "MIN_CONTACT_S",
    "MIN_SWING_S",
    "GaitCycle",
    "GaitEvents",
    "gait_events",
    "find_gait_cycles",
]

UNITS = ("stride", "step")
#: (shortest, longest) cycle in seconds when not given. Bandai walks: strides 0.9-2.3 s.
DEFAULT_DURATION_S = {"stride": (0.4, 3.0), "step": (0.2, 1.5)}
#: Least horizontal travel of the body root over a cycle, in figure scales (Bandai ~ 80 cm).
MIN_PROGRESS_FRACTION = {"stride": 0.2, "step": 0.1}
GAP_FILL_S = 0.07  # a contact broken for up to this long is one contact (2 frames at 30 fps)
MIN_CONTACT_S = 0.05  # shorter contacts are noise
MIN_SWING_S = 0.1  # a foot must be off the ground this long before it strikes


@dataclass(frozen=True)
class GaitCycle:
    """Frames ``[start, end)`` of one stride or step, led by ``foot``'s heel strike."""

    start: int
    end: int
    foot: str
    confidence: float
    unit: str = "stride"

    @property
    def n_frames(self) -> int:
        return self.end - self.start


@dataclass(frozen=True)
class GaitEvents:
    """Heel strikes of a motion: ``strikes[foot]`` are frame indices, ascending.

    ``root_xz`` (F, 2) is the body root's horizontal path and ``scale`` the figure scale,
    both in file units.
    """

    strikes: dict[str, np.ndarray]
    root_xz: np.ndarray
    scale: float
    fps: float

    def progress(self, start: int, end: int) -> float:
        """Horizontal distance the body root covers from frame ``start`` to ``end``."""
        e = min(end, self.root_xz.shape[0] - 1)
        return float(np.linalg.norm(self.root_xz[e] - self.root_xz[start]))


def _runs(flags: np.ndarray) -> list[tuple[int, int, bool]]:
    """Runs ``(start, end, value)`` of a boolean track, end exclusive."""
    if flags.size == 0:
        return []
    edges = np.flatnonzero(flags[1:] != flags[:-1]) + 1
    bounds = np.concatenate([[0], edges, [flags.size]])
    return [(int(a), int(b), bool(flags[a])) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


def _clean(flags: np.ndarray, gap: int, shortest: int) -> np.ndarray:
    out = flags.copy()
    runs = _runs(out)
    for k, (a, b, on) in enumerate(runs):  # fill short gaps between two contacts
        if not on and 0 < k < len(runs) - 1 and b - a <= gap:
            out[a:b] = True
    for a, b, on in _runs(out):  # drop short contacts
        if on and b - a < shortest:
            out[a:b] = False
    return out


def _strikes(flags: np.ndarray, min_swing: int) -> np.ndarray:
    runs = _runs(flags)
    return np.array(
        [a for k, (a, b, on) in enumerate(runs)
         if on and k > 0 and runs[k - 1][1] - runs[k - 1][0] >= min_swing],
        dtype=np.int64,
    )


def gait_events(motion: Motion, positions=None) -> GaitEvents:
    """Heel strikes of each foot (see the module notes); none without two legs."""
    if not isinstance(motion, Motion):
        raise MotionError(f"gait_events needs a Motion, got {type(motion).__name__}")
    p = forward_kinematics(motion) if positions is None else np.asarray(positions, float)
    root_xz = p[:, body_root(motion.skeleton)][:, [0, 2]]
    legs = find_leg_chains(motion.skeleton)
    if len(legs) != 2:
        return GaitEvents({}, root_xz, figure_scale(motion, p), motion.fps)
    names = {"L": "left", "R": "right"}
    feet = {names.get(leg.side, f"leg{leg.side}"): leg.ankle for leg in legs}
    _, contacts, scale = detect_foot_contacts(motion, p, tuple(feet.values()))
    fps = motion.fps
    gap = int(round(GAP_FILL_S * fps))
    shortest = max(1, int(round(MIN_CONTACT_S * fps)))
    min_swing = max(1, int(round(MIN_SWING_S * fps)))
    strikes = {
        foot: _strikes(_clean(contacts[:, k], gap, shortest), min_swing)
        for k, foot in enumerate(feet)
    }
    return GaitEvents(strikes, root_xz, scale, fps)


def _regularity(durations: np.ndarray) -> np.ndarray:
    if durations.size < 2:
        return np.ones(durations.size)
    m = float(np.median(durations))
    return np.clip(1.0 - 2.0 * np.abs(durations / m - 1.0), 0.0, 1.0)


def _bounds(unit: str, min_duration, max_duration) -> tuple[float, float]:
    lo, hi = DEFAULT_DURATION_S[unit]
    lo = lo if min_duration is None else float(min_duration)
    hi = hi if max_duration is None else float(max_duration)
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 <= lo <= hi):
        raise MotionError(
            f"durations must satisfy 0 <= min_duration <= max_duration, got {lo} and {hi}"
        )
    return lo, hi


def find_gait_cycles(
    motion: Motion,
    *,
    unit: str = "stride",
    foot: str | None = None,
    min_duration: float | None = None,
    max_duration: float | None = None,
    events: GaitEvents | None = None,
) -> list[GaitCycle]:
    """Strides or steps of a motion, ordered by start frame.

    Parameters
    ----------
    motion : Motion
    unit : {"stride", "step"}
        A stride runs between two heel strikes of the same foot, a step between strikes
        of alternate feet.
    foot : str, optional
        ``None`` (auto): for strides, the strides of the foot that has more of them (the
        higher total confidence on a tie), so they tile the walk without overlapping; for
        steps, every step. ``"both"``: strides of both feet (they overlap by half). A foot
        name (``"left"``, ``"right"``): only cycles led by that foot.
    min_duration, max_duration : float, optional
        Bounds on a cycle's duration in seconds; default :data:`DEFAULT_DURATION_S`.
    events : GaitEvents, optional
        Precomputed :func:`gait_events` of the motion.

    Returns
    -------
    list of GaitCycle
        Empty when the motion has no cycle (a bow, standing, no legs).
    """
    if unit not in UNITS:
        raise MotionError(f"unit must be one of {', '.join(UNITS)}, got {unit!r}")
    lo, hi = _bounds(unit, min_duration, max_duration)
    ev = gait_events(motion) if events is None else events
    if len(ev.strikes) != 2:
        return []
    if foot is not None and foot != "both" and foot not in ev.strikes:
        return []
    least = MIN_PROGRESS_FRACTION[unit] * ev.scale
    order = sorted((int(f), name) for name, fs in ev.strikes.items() for f in fs)
    found: list[tuple[int, int, str, float, float]] = []  # start, end, foot, balance, progress
    for i, (a, fa) in enumerate(order):
        if unit == "step":
            if i + 1 >= len(order) or order[i + 1][1] == fa:
                continue
            b, balance = order[i + 1][0], 1.0
        else:
            nxt = next((k for k in range(i + 1, len(order)) if order[k][1] == fa), None)
            if nxt is None:
                continue
            between = [f for f, name in order[i + 1 : nxt] if name != fa]
            if len(between) != 1:
                continue
            b = order[nxt][0]
            phi = (between[0] - a) / (b - a)
            balance = max(0.0, 1.0 - 2.0 * abs(phi - 0.5))
        seconds = (b - a) / ev.fps
        progress = ev.progress(a, b)
        if lo <= seconds <= hi and progress >= least and b > a:
            found.append((a, b, fa, balance, progress))
    if not found:
        return []
    durations = np.array([b - a for a, b, *_ in found], dtype=np.float64)
    regular = _regularity(durations)
    cycles = [
        GaitCycle(a, b, fa, round(float(r * bal * min(1.0, prog / (2.0 * least))), 3), unit)
        for (a, b, fa, bal, prog), r in zip(found, regular, strict=True)
    ]
    if foot == "both" or (foot is None and unit == "step"):
        return cycles
    if foot is None:
        def rank(name: str) -> tuple[int, float, int]:
            mine = [c for c in cycles if c.foot == name]
            return (len(mine), sum(c.confidence for c in mine), name == "left")

        foot = max(ev.strikes, key=rank)
    return [c for c in cycles if c.foot == foot]
