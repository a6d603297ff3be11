"""Motion quality metrics, to vet blends before an expert sees them and to check output.

All metrics work on world joint positions from forward kinematics, in the file's length
unit (Bandai: cm) and seconds.

- **Foot contacts**: a foot joint (found by name, see :func:`foot_joints`) is in contact
  at a frame when its height is within ``height_tolerance`` of its own floor level (the
  5th percentile of its height over the clip, so the ground need not be at y = 0) and its
  horizontal speed is below ``speed_limit``. Tolerances default to fractions of the
  figure's scale, the median height of the body root above the feet's floor.
- **Foot skating**: mean horizontal speed (units/s) of the feet over their contact frames.
- **Jitter**: RMS over joints and frames of the second difference of positions times
  ``fps**2`` (an acceleration, units/s^2): the high-frequency energy; ``jerk`` is the same
  with the third difference (units/s^3), more sensitive to pops. ``frame_jerk`` gives the
  jerk per frame (the mean over joints of its magnitude), whose 95th percentile compares
  the roughness of a blend with that of its seeds without a few frames dominating.
- **Joint-speed outliers**: speed samples that are one-step spikes (``SPIKE_RATIO`` times
  both neighbours plus a slack: pops and glitches) or above an absolute limit of
  ``SPEED_LIMIT_SCALES_PER_S`` figure scales per second, as a fraction of all samples;
  plus the maximum joint speed.

:func:`quality_report` gathers them in a JSON-ready dict; :func:`compare_to_seeds` flags
a blend whose metrics are far outside those of the motions it was blended from.
"""

from __future__ import annotations

import re
from typing import NamedTuple

import numpy as np

from app.motion.errors import ShapeError
from app.motion.kinematics import forward_kinematics
from app.motion.pose import body_root
from app.motion.skeleton import Motion, Skeleton

__all__ = [
    "HEIGHT_TOLERANCE_FRACTION",
    "SPEED_LIMIT_FRACTION_PER_S",
    "SPIKE_RATIO",
    "SPIKE_SLACK_FRACTION_PER_S",
    "SPEED_LIMIT_SCALES_PER_S",
    "foot_joints",
    "figure_scale",
    "joint_speeds",
    "foot_contacts",
    "FootContacts",
    "detect_foot_contacts",
    "foot_skating",
    "jitter",
    "jerk",
    "frame_jerk",
    "speed_outliers",
    "quality_report",
    "compare_to_seeds",
    "COMPARED_METRICS",
]

HEIGHT_TOLERANCE_FRACTION = 0.04  # of the figure scale (Bandai: about 3.6 cm)
SPEED_LIMIT_FRACTION_PER_S = 0.5  # of the figure scale per second (Bandai: about 45 cm/s)
SPIKE_RATIO = 3.0  # a joint speed this many times both neighbours' is a spike
SPIKE_SLACK_FRACTION_PER_S = 0.5  # of the figure scale per second, added to the spike test
SPEED_LIMIT_SCALES_PER_S = 15.0  # joint speeds above this many figure scales/s are outliers
_FLOOR_PERCENTILE = 5.0
_FOOT_RE = re.compile(r"(foot|ankle|toe|heel|ball)", re.IGNORECASE)

# metric -> (direction, slack). "higher" metrics are bad when large, "lower" ones when
# small. The slack keeps seeds with near-zero values from flagging every blend; for
# metrics with a length unit it is in figure scales (so it means the same in cm or m;
# the values in the comments are for Bandai's scale of about 85 cm), else absolute.
COMPARED_METRICS: dict[str, tuple[str, float]] = {
    "foot_skating": ("higher", 0.025),  # scales/s (about 2 cm/s)
    "jitter": ("higher", 0.6),  # scales/s^2 (about 50 cm/s^2)
    "jerk": ("higher", 25.0),  # scales/s^3 (about 2,100 cm/s^3)
    "max_joint_speed": ("higher", 0.6),  # scales/s (about 50 cm/s)
    "speed_outlier_fraction": ("higher", 0.002),  # fraction of samples
    "contact_fraction": ("lower", 0.05),  # fraction of foot-frames
}
_UNITLESS = {"speed_outlier_fraction", "contact_fraction"}


def _positions(x) -> np.ndarray:
    p = np.asarray(x, dtype=np.float64)
    if p.ndim != 3 or p.shape[2] != 3 or p.shape[0] < 1:
        raise ShapeError(f"positions must have shape (n_frames, n_joints, 3), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ShapeError("positions must be finite")
    return p


def _fps(fps) -> float:
    f = float(fps)
    if not np.isfinite(f) or f <= 0:
        raise ShapeError(f"fps must be finite and > 0, got {fps}")
    return f


def foot_joints(skeleton: Skeleton, positions=None) -> tuple[int, ...]:
    """Indices of the joints that touch the ground.

    Joints whose name contains foot, ankle, toe, heel or ball (any case). When no name
    matches, falls back on the skeleton's shape: the two leaf joints lowest on average
    in ``positions`` (F, J, 3) (or in the rest pose when not given), with their parents.
    """
    named = tuple(i for i, n in enumerate(skeleton.names) if _FOOT_RE.search(n))
    if named:
        return named
    leaves = [i for i in range(skeleton.n_joints) if not skeleton.children(i)]
    if positions is None:
        rest = Motion(skeleton, 1.0, np.zeros((1, skeleton.n_joints, 3)),
                      skeleton.offsets[None].copy())
        positions = forward_kinematics(rest)
    p = _positions(positions)
    heights = p[:, leaves, 1].mean(axis=0)
    lowest = [leaves[k] for k in np.argsort(heights, kind="stable")[:2]]
    chosen = set(lowest)
    for i in lowest:
        if skeleton.parents[i] > 0:
            chosen.add(int(skeleton.parents[i]))
    return tuple(sorted(chosen))


def figure_scale(motion: Motion, positions=None, feet=None) -> float:
    """Median height of the body root above the feet's floor (file units); Bandai ~ 85 cm."""
    p = forward_kinematics(motion) if positions is None else _positions(positions)
    feet = foot_joints(motion.skeleton, p) if feet is None else tuple(feet)
    floor = np.percentile(p[:, list(feet), 1], _FLOOR_PERCENTILE) if feet else np.min(p[..., 1])
    scale = float(np.median(p[:, body_root(motion.skeleton), 1]) - floor)
    if not scale > 0:  # a figure lying flat or upside down: fall back on its extent
        scale = float(np.ptp(p.reshape(-1, 3), axis=0).max()) or 1.0
    return scale


def joint_speeds(positions, fps: float) -> np.ndarray:
    """Speeds (F - 1, J) of every joint between consecutive frames, units/s."""
    p = _positions(positions)
    return np.linalg.norm(np.diff(p, axis=0), axis=-1) * _fps(fps)


def _horizontal_speed(p: np.ndarray, fps: float) -> np.ndarray:
    """(F, K) horizontal speeds, central differences (one-sided at the ends)."""
    xz = p[..., [0, 2]]
    if p.shape[0] < 2:
        return np.zeros(p.shape[:2])
    v = np.gradient(xz, axis=0) * fps
    return np.linalg.norm(v, axis=-1)


def foot_contacts(
    positions,
    feet,
    fps: float,
    *,
    height_tolerance: float,
    speed_limit: float,
) -> np.ndarray:
    """Contact flags (F, K) for the K joints in ``feet``.

    Parameters
    ----------
    positions : (F, J, 3) world positions
    feet : sequence of K joint indices
    fps : frames per second
    height_tolerance : float
        Height above the joint's own floor level (its 5th-percentile height) still
        counted as touching, units.
    speed_limit : float
        Horizontal speed above which a low foot is passing, not planted, units/s.
    """
    p = _positions(positions)[:, list(feet)]
    if p.shape[1] == 0:
        return np.zeros((p.shape[0], 0), dtype=bool)
    floor = np.percentile(p[..., 1], _FLOOR_PERCENTILE, axis=0)
    low = p[..., 1] - floor <= height_tolerance
    slow = _horizontal_speed(p, _fps(fps)) <= speed_limit
    return low & slow


class FootContacts(NamedTuple):
    """What :func:`detect_foot_contacts` found."""

    feet: tuple[int, ...]  #: the K foot joints
    flags: np.ndarray  #: (F, K) bool, a foot on the ground
    scale: float  #: the figure scale the thresholds are fractions of (:func:`figure_scale`)


def detect_foot_contacts(motion: Motion, positions=None, feet=None) -> FootContacts:
    """Foot contacts with the core's default thresholds, the one detection the style
    transfer's foot clean-up, the viewer's contact rings and the gait cycles all use.

    Parameters
    ----------
    motion : Motion
    positions : (F, J, 3) world positions of ``motion``, optional (forward kinematics when
        not given; pass them when already computed)
    feet : sequence of K joint indices, optional
        Default :func:`foot_joints` (every joint named like a foot).

    The thresholds are ``HEIGHT_TOLERANCE_FRACTION`` and ``SPEED_LIMIT_FRACTION_PER_S``
    times the figure scale (:func:`figure_scale` over these feet), so they mean the same
    in centimetres or metres.
    """
    p = forward_kinematics(motion) if positions is None else _positions(positions)
    feet = foot_joints(motion.skeleton, p) if feet is None else tuple(int(i) for i in feet)
    scale = figure_scale(motion, p, feet)
    flags = foot_contacts(
        p,
        feet,
        motion.fps,
        height_tolerance=HEIGHT_TOLERANCE_FRACTION * scale,
        speed_limit=SPEED_LIMIT_FRACTION_PER_S * scale,
    )
    return FootContacts(feet, flags, scale)


def foot_skating(positions, feet, contacts, fps: float) -> np.ndarray:
    """Mean horizontal speed (K,) of each foot joint over its contact frames, units/s.

    NaN for a joint that is never in contact.
    """
    p = _positions(positions)[:, list(feet)]
    c = np.asarray(contacts, dtype=bool)
    if c.shape != p.shape[:2]:
        raise ShapeError(f"contacts must have shape {p.shape[:2]}, got {c.shape}")
    v = _horizontal_speed(p, _fps(fps))
    n = c.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, (v * c).sum(axis=0) / np.maximum(n, 1), np.nan)


def jitter(positions, fps: float) -> float:
    """RMS second difference of positions times fps**2 (units/s^2); 0 below 3 frames."""
    p = _positions(positions)
    if p.shape[0] < 3:
        return 0.0
    a = np.diff(p, n=2, axis=0) * _fps(fps) ** 2
    return float(np.sqrt(np.mean(np.sum(a * a, axis=-1))))


def jerk(positions, fps: float) -> float:
    """RMS third difference of positions times fps**3 (units/s^3); 0 below 4 frames."""
    p = _positions(positions)
    if p.shape[0] < 4:
        return 0.0
    j = np.diff(p, n=3, axis=0) * _fps(fps) ** 3
    return float(np.sqrt(np.mean(np.sum(j * j, axis=-1))))


def frame_jerk(positions, fps: float) -> np.ndarray:
    """Per-frame jerk (F - 3,): the mean over joints of ``|third difference| * fps**3``.

    Units/s^3; empty below 4 frames. Sample ``t`` covers frames ``t .. t + 3``.
    """
    p = _positions(positions)
    if p.shape[0] < 4:
        return np.zeros(0)
    j = np.linalg.norm(np.diff(p, n=3, axis=0), axis=-1) * _fps(fps) ** 3
    return j.mean(axis=1)


def speed_outliers(
    speeds,
    *,
    spike_ratio: float = SPIKE_RATIO,
    slack: float = 0.0,
    limit: float = np.inf,
) -> np.ndarray:
    """Outlier flags (F - 1, J) for joint speeds (F - 1, J), units/s.

    Real joints speed up and slow down smoothly, so a sample is an outlier when it is a
    one-step spike, ``v_t > spike_ratio * max(v_{t-1}, v_{t+1}) + slack`` (a pop or a
    glitch), or when it exceeds the absolute ``limit``.
    """
    v = np.asarray(speeds, dtype=np.float64)
    if v.ndim != 2:
        raise ShapeError(f"speeds must have shape (n_steps, n_joints), got {v.shape}")
    out = v > limit
    if v.shape[0] >= 2:
        prev = np.concatenate([v[1:2], v[:-1]])  # at the ends, the one neighbour counts
        nxt = np.concatenate([v[1:], v[-2:-1]])
        out |= v > spike_ratio * np.maximum(prev, nxt) + slack
    return out


def quality_report(
    motion: Motion,
    *,
    feet=None,
    height_tolerance: float | None = None,
    speed_limit: float | None = None,
) -> dict:
    """All quality metrics of a motion, as a JSON-ready dict.

    Parameters
    ----------
    motion : Motion
    feet : sequence of joint indices, optional
        Ground-contact joints; default :func:`foot_joints`.
    height_tolerance, speed_limit : float, optional
        Contact thresholds (units, units/s); default ``HEIGHT_TOLERANCE_FRACTION`` and
        ``SPEED_LIMIT_FRACTION_PER_S`` times the figure scale.

    Returns
    -------
    dict
        ``n_frames``, ``fps``, ``scale``, ``feet`` (names), ``contact_fraction``,
        ``contacts_per_foot`` (name -> fraction), ``foot_skating`` (units/s, mean over
        all contact frames, 0 when there are none), ``skating_per_foot`` (name -> units/s
        or None), ``jitter`` (units/s^2), ``jerk`` (units/s^3), ``max_joint_speed``
        (units/s), ``max_joint_speed_joint``, ``p99_joint_speed``,
        ``speed_outlier_fraction``, ``speed_outliers`` (count).
    """
    if not isinstance(motion, Motion):
        raise ShapeError(f"quality_report needs a Motion, got {type(motion).__name__}")
    p = forward_kinematics(motion)
    fps = motion.fps
    names = motion.skeleton.names
    feet = foot_joints(motion.skeleton, p) if feet is None else tuple(int(i) for i in feet)
    scale = figure_scale(motion, p, feet)
    h_tol = HEIGHT_TOLERANCE_FRACTION * scale if height_tolerance is None else height_tolerance
    v_lim = SPEED_LIMIT_FRACTION_PER_S * scale if speed_limit is None else speed_limit
    contacts = foot_contacts(p, feet, fps, height_tolerance=h_tol, speed_limit=v_lim)
    skate = foot_skating(p, feet, contacts, fps)
    v_h = _horizontal_speed(p[:, list(feet)], fps) if feet else np.zeros((p.shape[0], 0))
    n_contact = int(contacts.sum())
    speeds = joint_speeds(p, fps)
    outliers = speed_outliers(speeds, slack=SPIKE_SLACK_FRACTION_PER_S * scale,
                              limit=SPEED_LIMIT_SCALES_PER_S * scale)
    if speeds.size:
        flat = int(np.argmax(speeds))
        max_speed = float(speeds.flat[flat])
        max_joint = names[flat % speeds.shape[1]]
        p99 = float(np.percentile(speeds, 99))
    else:
        max_speed, max_joint, p99 = 0.0, None, 0.0
    return {
        "n_frames": motion.n_frames,
        "fps": float(fps),
        "scale": scale,
        "height_tolerance": float(h_tol),
        "speed_limit": float(v_lim),
        "feet": [names[i] for i in feet],
        "contact_fraction": float(contacts.mean()) if contacts.size else 0.0,
        "contacts_per_foot": {names[i]: float(contacts[:, k].mean())
                              for k, i in enumerate(feet)},
        "foot_skating": float((v_h * contacts).sum() / n_contact) if n_contact else 0.0,
        "skating_per_foot": {names[i]: (None if np.isnan(skate[k]) else float(skate[k]))
                             for k, i in enumerate(feet)},
        "jitter": jitter(p, fps),
        "jerk": jerk(p, fps),
        "max_joint_speed": max_speed,
        "max_joint_speed_joint": max_joint,
        "p99_joint_speed": p99,
        "speed_outlier_fraction": float(outliers.mean()) if outliers.size else 0.0,
        "speed_outliers": int(outliers.sum()),
    }


def compare_to_seeds(
    blend_report: dict,
    seed_reports,
    factor: float = 2.0,
) -> tuple[bool, list[str]]:
    """Flag a blend whose metrics fall far outside those of its seeds.

    For each metric of :data:`COMPARED_METRICS`, a "higher is worse" metric is flagged
    when ``blend > factor * max(seeds) + slack``, a "lower is worse" one when
    ``blend < min(seeds) / factor - slack``. Slacks of metrics with a length unit are
    multiplied by the seeds' mean figure ``scale`` (reports carry it).

    Parameters
    ----------
    blend_report : dict
        :func:`quality_report` of the blend.
    seed_reports : sequence of dict
        Reports of the motions blended (usually two).
    factor : float
        How far outside the seeds' range counts as far (> 1).

    Returns
    -------
    flagged : bool
    reasons : list of str
        One sentence per flagged metric, e.g. ``"foot_skating 12.3 is more than 2 x the
        seeds' worst 4.10 (+ 2 slack)"``.
    """
    seeds = list(seed_reports)
    if not seeds:
        raise ShapeError("compare_to_seeds needs at least one seed report")
    if not np.isfinite(factor) or factor <= 1.0:
        raise ShapeError(f"factor must be a finite number > 1, got {factor}")
    try:
        scale = float(np.mean([float(r["scale"]) for r in seeds]))
    except KeyError:
        raise ShapeError("seed report is missing the metric 'scale'") from None
    reasons: list[str] = []
    for key, (direction, rel_slack) in COMPARED_METRICS.items():
        slack = rel_slack if key in _UNITLESS else rel_slack * scale
        try:
            value = float(blend_report[key])
            seed_values = [float(s[key]) for s in seeds]
        except KeyError:
            raise ShapeError(f"report is missing the metric {key!r}") from None
        if direction == "higher":
            ref = max(seed_values)
            if value > factor * ref + slack:
                reasons.append(
                    f"{key} {value:.4g} is more than {factor:g} x the seeds' worst {ref:.4g} "
                    f"(+ {slack:.3g} slack)"
                )
        else:
            ref = min(seed_values)
            if value < ref / factor - slack:
                reasons.append(
                    f"{key} {value:.4g} is less than the seeds' lowest {ref:.4g} / {factor:g} "
                    f"(- {slack:.3g} slack)"
                )
    return bool(reasons), reasons
