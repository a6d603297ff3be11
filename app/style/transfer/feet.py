"""Feet (sec. 7, step 6): foot contacts, carrying them from the input to the output, the
foot-skate clean-up (two-bone leg IK, `app.motion.ik`) and the skating it leaves."""

from __future__ import annotations

import logging

import numpy as np

from app.motion.kinematics import forward_kinematics
from app.motion.skeleton import Motion

__all__ = [
    "DEFAULT_CARRY_FRAMES",
    "DEFAULT_MIN_CONTACT_FRAMES",
    "DEFAULT_MIN_SLIDE",
    "clean_up_feet",
    "detect_contacts",
    "foot_cleanup",
    "map_contacts",
    "real_contacts",
    "skating_speed",
]

#: Shortest contact phase pinned (frames): a foot low and slow for less is passing.
DEFAULT_MIN_CONTACT_FRAMES = 3
#: Least horizontal travel of a foot within a contact phase (file units; Bandai: cm) for
#: the phase to be pinned; 0 pins every contact. While each correction faded out and in
#: again around every contact, pinning a foot that hardly slid changed the leg's motion
#: more than it removed skating, and a 1 cm bound paid off; with the correction carried
#: over the swing (`DEFAULT_CARRY_FRAMES`) it no longer does (below).
DEFAULT_MIN_SLIDE = 0.0
#: Longest swing (frames) over which a leg's correction is carried from one pinned contact
#: to the next instead of fading out and in again within 4 frames
#: (`app.motion.ik.remove_foot_skating`); 1.5 s at 30 fps holds every walking stride.
#: The fades made the swinging foot hurry back to its own path and out again, which the
#: Effort rating reads as strength. On the 60 s bench input with per-snippet targets
#: (`bench.bench_transfer` part b), each walk slice's rating against its standalone blend
#: (largest over the slices; skating after the clean-up, cm/s, from 7.2 before):
#: fading, contacts of 6+ frames sliding 1+ cm pinned: 0.18 (Weight +0.10-0.15), 3.7;
#: carried 30 frames, same contacts: 0.15, 4.1; carried 30, every contact of 3+ frames:
#: 0.14, 3.8; carried 45: 0.14, 3.9 (with K = 5 candidates 0.14 against 0.15 at 30).
DEFAULT_CARRY_FRAMES = 45
#: Share of the leg's length over which the clean-up softens straightening a leg
#: (`app.motion.ik.solve_two_bone`'s ``soft``). Pinning a foot often asks a leg that is
#: nearly straight to straighten further, and there the knee snaps: over 6 walk blends
#: the clean-up doubled the frames with the hip-ankle distance above 0.995 of the leg's
#: length and raised the knees' mean squared speed by 15-35 %, which the Effort rating
#: reads as strength. Largest drift of a slice from its standalone blend on the 60 s bench
#: input (part b) for soft 0 / 0.01 / 0.02 / 0.04: 0.092 / 0.094 / 0.069 / 0.071 with the
#: bench's database seed 0, 0.289 / 0.267 / 0.249 / 0.243 with seed 1; skating after the
#: clean-up unchanged (4.04-4.08 and 3.76-3.77 cm/s).
DEFAULT_SOFT_REACH = 0.04


def _below(feet, leg, parents) -> list[int]:
    """Indices into ``feet`` of the foot joints at or below the leg's ankle."""
    out = []
    for k, j in enumerate(feet):
        while j >= 0 and j != leg.ankle:
            j = int(parents[j])
        if j == leg.ankle:
            out.append(k)
    return out


def _own(feet, leg, parents) -> list[int]:
    """Indices into ``feet`` of the leg's ankle, else of the foot joints below it."""
    return [k for k, j in enumerate(feet) if j == leg.ankle] or _below(feet, leg, parents)


log = logging.getLogger(__name__)


def detect_contacts(motion: Motion) -> tuple[tuple[int, ...], np.ndarray]:
    """Foot joints and their contact flags (F, K): `app.motion.quality.detect_foot_contacts`."""
    from app.motion import quality

    found = quality.detect_foot_contacts(motion)
    return found.feet, found.flags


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


def real_contacts(
    flags: np.ndarray,
    positions: np.ndarray,
    feet,
    fps: float = 30.0,
    *,
    min_frames: int = DEFAULT_MIN_CONTACT_FRAMES,
    min_slide: float = DEFAULT_MIN_SLIDE,
) -> np.ndarray:
    """``flags`` (F, K) without the contact phases that are too short to be a planted foot
    (fewer than ``min_frames`` frames) or in which the foot hardly slides (horizontal
    travel from its mean position under ``min_slide`` file units): pinning those changes
    the legs without removing visible skating."""
    from app.motion.ik import contact_phases

    out = np.zeros_like(flags, dtype=bool)
    for k, j in enumerate(feet):
        xz = positions[:, j][:, [0, 2]]
        for s, e in contact_phases(flags[:, k]):
            if e - s < min_frames:
                continue
            travel = np.linalg.norm(xz[s:e] - xz[s:e].mean(axis=0), axis=1).max()
            if travel >= min_slide:
                out[s:e, k] = True
    return out


def foot_cleanup(
    motion: Motion,
    contacts_from: tuple[tuple[int, ...], np.ndarray] | None = None,
    *,
    min_frames: int = DEFAULT_MIN_CONTACT_FRAMES,
    min_slide: float = DEFAULT_MIN_SLIDE,
    carry_frames: int = DEFAULT_CARRY_FRAMES,
    soft_reach: float = DEFAULT_SOFT_REACH,
) -> tuple[Motion, float, float]:
    """Pin the feet during contacts and measure skating before/after.

    Contacts are detected on ``motion`` unless ``contacts_from`` gives ``(feet, flags)``.
    Each leg is pinned where its ankle joint is in contact (a toe-only contact, the heel
    lifting, is left free); legs whose ankle is not a foot joint use their other foot
    joints' flags. Only real contacts are pinned (`real_contacts`: at least ``min_frames``
    long, the foot sliding at least ``min_slide``); skating is measured on all of them.
    Between pinned contacts at most ``carry_frames`` apart the correction is carried over
    the swing; it holds still while any foot joint of the leg is in contact, so unpinned
    contacts (a toe after the heel lifts) keep their own motion.
    """
    from app.motion import ik

    feet, contacts = detect_contacts(motion) if contacts_from is None else contacts_from
    before = skating_speed(motion, feet, contacts)
    legs = ik.find_leg_chains(motion.skeleton)
    if not legs or not len(feet):
        log.warning("foot clean-up skipped: no legs or foot joints found")
        return motion, before, before
    per_leg = np.zeros((motion.n_frames, len(legs)), dtype=bool)
    touching = np.zeros_like(per_leg)
    parents = motion.skeleton.parents
    pin = real_contacts(
        np.asarray(contacts, dtype=bool),
        forward_kinematics(motion),
        feet,
        motion.fps,
        min_frames=min_frames,
        min_slide=min_slide,
    )
    for n, leg in enumerate(legs):
        own = _own(feet, leg, parents)
        per_leg[:, n] = pin[:, own].any(axis=1) if own else False
        below = _below(feet, leg, parents)
        touching[:, n] = np.asarray(contacts, dtype=bool)[:, below].any(axis=1) if below else False
    fixed = ik.remove_foot_skating(
        motion, per_leg, legs=legs, carry_frames=carry_frames, hold=touching,
        soft_reach=soft_reach,
    )
    after = skating_speed(fixed, feet, contacts)
    return fixed, before, after

def clean_up_feet(out: Motion, Y: Motion, snippets, starts, contacts: str, clean_feet: bool):
    """Step 6 of the transfer: pin the feet during contacts; skating before and after.

    Contacts are detected on ``out`` (``contacts="output"``) or on ``Y`` and mapped onto
    the output snippet by snippet (``"input"``). Without ``clean_feet`` the motion is
    returned unchanged and both speeds are its skating on those contacts.
    """
    if contacts == "input":
        feet_in, flags_in = detect_contacts(Y)
        given = (
            feet_in,
            map_contacts(
                flags_in,
                [(s.input_start, s.input_end) for s in snippets],
                list(zip(starts[:-1].tolist(), starts[1:].tolist(), strict=True)),
            ),
        )
    else:
        given = None
    if clean_feet:
        return foot_cleanup(out, given)
    if given is not None:
        skate = skating_speed(out, *given)
    else:
        skate = skating_speed(out, *detect_contacts(out))
    return out, skate, skate
