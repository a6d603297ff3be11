"""Feet (sec. 7, step 6): foot contacts, carrying them from the input to the output, the
foot-skate clean-up (two-bone leg IK, `app.motion.ik`) and the skating it leaves."""

from __future__ import annotations

import logging

import numpy as np

from app.motion.kinematics import forward_kinematics
from app.motion.skeleton import Motion

__all__ = ["detect_contacts", "foot_cleanup", "map_contacts", "skating_speed"]

log = logging.getLogger(__name__)


def detect_contacts(motion: Motion) -> tuple[tuple[int, ...], np.ndarray]:
    """Foot joints and their contact flags (F, K) with `app.motion.quality`'s defaults."""
    from app.motion import quality

    p = forward_kinematics(motion)
    feet = quality.foot_joints(motion.skeleton, p)
    scale = quality.figure_scale(motion, p, feet)
    contacts = quality.foot_contacts(
        p,
        feet,
        motion.fps,
        height_tolerance=quality.HEIGHT_TOLERANCE_FRACTION * scale,
        speed_limit=quality.SPEED_LIMIT_FRACTION_PER_S * scale,
    )
    return feet, contacts


def skating_speed(motion: Motion, feet, contacts) -> float:
    """Mean horizontal foot speed over all contact frames (units/s; 0 without contacts)."""
    from app.motion import quality

    c = np.asarray(contacts, dtype=bool)
    if c.size == 0 or not c.any():
        return 0.0
    per_foot = quality.foot_skating(forward_kinematics(motion), feet, c, motion.fps)
    n = c.sum(axis=0)
    ok = n > 0
    return float((per_foot[ok] * n[ok]).sum() / n[ok].sum())


def map_contacts(
    contacts: np.ndarray, input_ranges: list[tuple[int, int]], output_ranges: list[tuple[int, int]]
) -> np.ndarray:
    """Input contact flags (T, K) carried to the output's frames, snippet by snippet.

    Output frame ``k`` of a piece covering input frames ``[a, b)`` takes the flags of
    input frame ``a + (k - o0) * (b - a - 1) / (o1 - o0 - 1)`` (rounded): each piece's
    time line is mapped linearly onto its snippet's.
    """
    n_out = output_ranges[-1][1]
    out = np.zeros((n_out, contacts.shape[1]), dtype=bool)
    for (a, b), (o0, o1) in zip(input_ranges, output_ranges, strict=True):
        n = o1 - o0
        src = np.full(n, float(a)) if n == 1 else np.linspace(a, b - 1, n)
        out[o0:o1] = contacts[np.rint(src).astype(np.int64)]
    return out


def foot_cleanup(
    motion: Motion, contacts_from: tuple[tuple[int, ...], np.ndarray] | None = None
) -> tuple[Motion, float, float]:
    """Pin the feet during contacts and measure skating before/after.

    Contacts are detected on ``motion`` unless ``contacts_from`` gives ``(feet, flags)``.
    Each leg is pinned where its ankle joint is in contact (a toe-only contact, the heel
    lifting, is left free); legs whose ankle is not a foot joint use their other foot
    joints' flags.
    """
    from app.motion import ik

    feet, contacts = detect_contacts(motion) if contacts_from is None else contacts_from
    before = skating_speed(motion, feet, contacts)
    legs = ik.find_leg_chains(motion.skeleton)
    if not legs or not len(feet):
        log.warning("foot clean-up skipped: no legs or foot joints found")
        return motion, before, before
    per_leg = np.zeros((motion.n_frames, len(legs)), dtype=bool)
    parents = motion.skeleton.parents
    for n, leg in enumerate(legs):
        own = [k for k, j in enumerate(feet) if j == leg.ankle]
        if not own:
            own = []
            for k, j in enumerate(feet):
                while j >= 0 and j != leg.ankle:
                    j = int(parents[j])
                if j == leg.ankle:
                    own.append(k)
        if own:
            per_leg[:, n] = contacts[:, own].any(axis=1)
    fixed = ik.remove_foot_skating(motion, per_leg, legs=legs)
    after = skating_speed(fixed, feet, contacts)
    return fixed, before, after
