"""Two-bone analytic leg IK and foot-skate clean-up.

A leg is the chain hip -> knee -> ankle (``LegChain``). `solve_two_bone` bends the knee
so that the hip-ankle distance matches the distance to a target, then swings the hip so
the ankle lands on the target; the ankle keeps its world orientation, so the foot and
toes below it stay put. `remove_foot_skating` uses it to pin each foot during its
contact phases: the pinned position is the foot's mean position over the phase, and the
correction fades in and out over ``blend_frames`` frames on each side (raised cosine) so
no pop appears where a phase starts or ends, or, between phases close enough
(``carry_frames``), turns from one pin into the next over the whole swing.

Only hip, knee and ankle rotations change; the root translation is never touched, so a
target out of reach (farther than the leg length) is approached as closely as possible
with a slightly bent knee rather than by moving the body.
"""

from __future__ import annotations

import dataclasses
import logging
import re
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from app.motion.errors import ShapeError, SkeletonMismatch
from app.motion.kinematics import global_transforms
from app.motion.rotations import expmap_continuous, expmap_to_matrix, matrix_to_expmap
from app.motion.skeleton import Motion, Skeleton

log = logging.getLogger(__name__)

__all__ = [
    "LegChain",
    "find_leg_chains",
    "solve_two_bone",
    "contact_phases",
    "remove_foot_skating",
    "DEFAULT_BLEND_FRAMES",
]

DEFAULT_BLEND_FRAMES = 4
# keep the knee this far (relative to the shorter bone) from fully straight or folded
_REACH_MARGIN = 1e-3

_SIDES = {"L": ("l", "left"), "R": ("r", "right")}
_HIP_WORDS = frozenset({"upperleg", "upleg", "thigh", "hip"})
_KNEE_WORDS = frozenset({"lowerleg", "lowleg", "loleg", "leg", "knee", "shin", "calf"})
_ANKLE_WORDS = frozenset({"foot", "ankle"})


@dataclass(frozen=True)
class LegChain:
    """Joint indices of one leg.

    Attributes
    ----------
    side : str
        ``"L"`` or ``"R"`` (or ``"0"``, ``"1"`` when found structurally).
    hip, knee, ankle : int
        Joint indices; ``knee``'s parent is ``hip`` and ``ankle``'s parent is ``knee``.
    """

    side: str
    hip: int
    knee: int
    ankle: int


def _tokens(name: str) -> list[str]:
    # split "UpperLeg_L", "LeftUpLeg", "l_thigh", "RightFoot" into lowercase tokens
    spaced = re.sub(r"([a-z])([A-Z])", r"\1 \2", name)
    return [t for t in re.split(r"[^A-Za-z0-9]+", spaced.lower()) if t]


def _side_of(name: str) -> str | None:
    toks = _tokens(name)
    for side, words in _SIDES.items():
        if any(t in words for t in toks):
            return side
    return None


def _matches(name: str, words: frozenset[str]) -> bool:
    """Whether the name without its side tokens is one of ``words`` ("UpperLeg_L")."""
    side_words = {w for ws in _SIDES.values() for w in ws}
    return "".join(t for t in _tokens(name) if t not in side_words) in words


def find_leg_chains(skeleton: Skeleton) -> list[LegChain]:
    """Find the legs of a skeleton.

    By name first: for each side (a ``L``/``Left`` or ``R``/``Right`` token in the joint
    name) an ankle joint named like ``Foot``/``Ankle`` whose parent is named like a knee
    (``LowerLeg``, ``Leg``, ``Knee``, ``Shin``, ``Calf``) whose parent is named like a hip
    (``UpperLeg``, ``UpLeg``, ``Thigh``, ``Hip``). Bandai's ``UpperLeg_L`` ->
    ``LowerLeg_L`` -> ``Foot_L`` and the common ``LeftUpLeg`` -> ``LeftLeg`` ->
    ``LeftFoot`` both match.

    Fallback (names not recognised), by topology only (OFFSET directions are not
    reliable: Bandai's bones all point along their local X): below the body root (the
    first joint with two or more children) the children whose subtrees are unbranched
    chains of at least three joints; when there are exactly two, their first three
    joints are hip, knee and ankle (the spine branches into neck and arms, so it is
    never taken).

    Returns
    -------
    list of LegChain
        Sorted by side; empty when no leg can be found.
    """
    names = skeleton.names
    parents = skeleton.parents
    legs: list[LegChain] = []
    for side in ("L", "R"):
        for a, name in enumerate(names):
            if _side_of(name) != side or not _matches(name, _ANKLE_WORDS):
                continue
            k = int(parents[a])
            if k < 0 or not _matches(names[k], _KNEE_WORDS):
                continue
            h = int(parents[k])
            if h < 0 or not _matches(names[h], _HIP_WORDS):
                continue
            legs.append(LegChain(side, h, k, a))
            break
    if len(legs) == 2:
        return legs
    return _structural_legs(skeleton)


def _structural_legs(skeleton: Skeleton) -> list[LegChain]:
    parents = skeleton.parents
    n = skeleton.n_joints
    children: list[list[int]] = [[] for _ in range(n)]
    for j in range(1, n):
        children[int(parents[j])].append(j)
    root = 0
    while len(children[root]) == 1:
        root = children[root][0]
    legs = []
    for c in children[root]:
        chain = [c]
        while len(children[chain[-1]]) == 1:
            chain.append(children[chain[-1]][0])
        if len(children[chain[-1]]) == 0 and len(chain) >= 3:
            legs.append(chain)
    if len(legs) != 2:
        return []
    return [LegChain(str(i), ch[0], ch[1], ch[2]) for i, ch in enumerate(legs)]


def _normalise(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 1e-12, n, 1.0), n[..., 0]


def _rotation_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Minimal rotations (N, 3, 3) taking directions ``u`` to ``v`` (N, 3)."""
    un, _ = _normalise(u)
    vn, _ = _normalise(v)
    axis = np.cross(un, vn)
    s = np.linalg.norm(axis, axis=-1)
    c = np.einsum("ij,ij->i", un, vn)
    angle = np.arctan2(s, c)
    e = axis / np.where(s > 1e-12, s, 1.0)[:, None] * angle[:, None]
    return expmap_to_matrix(e)


def solve_two_bone(
    hip: np.ndarray,
    knee: np.ndarray,
    ankle: np.ndarray,
    target: np.ndarray,
    *,
    bend_axis: np.ndarray | None = None,
    soft: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """World-space corrections placing the ankle of a two-bone chain on a target.

    Parameters
    ----------
    hip, knee, ankle, target : (N, 3) float
        World positions of the chain's joints and the wanted ankle positions.
    bend_axis : (N, 3) float, optional
        Axis to bend the knee about where the leg is (nearly) straight and the bend
        direction is therefore undefined. Default: the world X axis.
    soft : float
        Share of the leg's length ``a + b`` over which a stretch towards full extension is
        softened (``>= 0``; 0 reaches as far as the bones do). Near full extension the
        knee angle changes fastest for a small change of the hip-target distance, so a
        correction that straightens the leg there makes the knee snap. With ``soft``
        ``s > 0`` a distance ``d`` past ``(a + b)(1 - s)`` becomes
        ``(a + b)(1 - s) + (a + b) s (1 - exp(-excess / ((a + b) s)))``, which nears full
        extension without reaching it, but never shorter than the leg already is: a leg
        the motion itself straightens stays as straight. The ankle then stops short of
        a target out in that band (by at most ``(a + b) s``).

    Returns
    -------
    R_knee : (N, 3, 3)
        Rotation to pre-multiply onto the knee's world rotation (about the knee).
    R_hip : (N, 3, 3)
        Rotation to pre-multiply onto the hip's world rotation (about the hip), applied
        after ``R_knee``; the knee's world rotation becomes ``R_hip @ R_knee @ R_w``.

    Notes
    -----
    Law of cosines for the knee: with bone lengths ``a`` (hip-knee) and ``b``
    (knee-ankle) and ``d`` the hip-target distance clamped to ``[|a-b|, a+b]`` (less a
    small margin), the knee's interior angle becomes ``acos((a² + b² - d²) / (2ab))``.
    """
    H, K, A, P = (np.asarray(x, dtype=np.float64).reshape(-1, 3) for x in (hip, knee, ankle,
                                                                             target))
    if not (H.shape == K.shape == A.shape == P.shape):
        raise ShapeError(
            f"hip, knee, ankle and target must have the same shape (N, 3), got "
            f"{H.shape}, {K.shape}, {A.shape}, {P.shape}"
        )
    u = H - K
    v = A - K
    a = np.linalg.norm(u, axis=-1)
    b = np.linalg.norm(v, axis=-1)
    margin = _REACH_MARGIN * np.minimum(a, b)
    d = np.linalg.norm(P - H, axis=-1)
    if soft < 0 or not np.isfinite(soft):
        raise ShapeError(f"soft must be finite and >= 0, got {soft}")
    if soft > 0:
        band = (a + b) * soft
        start = a + b - band
        eased = start + band * (1.0 - np.exp(-np.maximum(d - start, 0.0) / band))
        own = np.linalg.norm(A - H, axis=-1)
        d = np.where(d > start, np.minimum(d, np.maximum(eased, own)), d)
    d = np.clip(d, np.abs(a - b) + margin, a + b - margin)
    cos_new = np.clip((a * a + b * b - d * d) / (2 * a * b), -1.0, 1.0)
    un, _ = _normalise(u)
    vn, _ = _normalise(v)
    cos_old = np.clip(np.einsum("ij,ij->i", un, vn), -1.0, 1.0)
    phi = np.arccos(cos_new) - np.arccos(cos_old)
    axis, s = _normalise(np.cross(u, v))
    fallback = np.tile([1.0, 0.0, 0.0], (len(H), 1)) if bend_axis is None else (
        _normalise(np.asarray(bend_axis, dtype=np.float64).reshape(-1, 3))[0]
        * np.ones((len(H), 1))
    )
    straight = s < 1e-6 * np.maximum(a * b, 1e-12)
    axis = np.where(straight[:, None], fallback, axis)
    R_knee = expmap_to_matrix(axis * phi[:, None])
    A1 = K + np.einsum("nab,nb->na", R_knee, v)
    R_hip = _rotation_between(A1 - H, P - H)
    return R_knee, R_hip


def contact_phases(contact: np.ndarray) -> list[tuple[int, int]]:
    """Runs of True in a (F,) boolean array as ``(start, end)`` pairs, end exclusive."""
    c = np.asarray(contact, dtype=bool).reshape(-1)
    if c.size == 0:
        return []
    edges = np.diff(np.concatenate([[0], c.astype(np.int8), [0]]))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1)
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def _pin_targets(
    p: np.ndarray,
    contact: np.ndarray,
    blend: int,
    *,
    carry: int = 0,
    hold: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame pinned positions (F, 3) and weights (F,) for one foot.

    Phase ``i`` pins the foot at ``pin_i`` (its mean position over the phase) with weight
    ``w_i(t)``: 1 inside, a raised cosine over ``blend`` frames on each side. Where the
    ramps of two phases overlap, the corrections ``w_i (pin_i - p)`` are averaged with
    their weights (normalised when they sum past 1), so the target never jumps from one
    pin to the next.

    Between two phases at most ``carry`` frames apart there is no fade: the correction at
    the end of the first, ``pin_i - p``, turns into the one at the start of the next over
    the whole gap (a smoothstep), so the swinging leg does not hurry back to its own path
    and out again within ``blend`` frames. The change advances only on frames outside
    ``hold`` (contacts that are not pinned, such as the toes after the heel lifts), so
    those do not slide.
    """
    F = len(p)
    phases = contact_phases(contact)
    free = np.ones(F, dtype=bool) if hold is None else ~np.asarray(hold, dtype=bool)
    total_w = np.zeros(F)
    correction = np.zeros((F, 3))
    ramp = 0.5 * (1.0 + np.cos(np.pi * np.arange(1, blend + 1) / (blend + 1)))
    joined = [phases[n + 1][0] - e <= carry for n, (_, e) in enumerate(phases[:-1])] + [False]
    for n, (s, e) in enumerate(phases):
        pin = p[s:e].mean(axis=0)
        lo = s if n and joined[n - 1] else max(0, s - blend)
        hi = e if joined[n] else min(F, e + blend)
        w = np.zeros(hi - lo)
        w[s - lo : e - lo] = 1.0
        w[: s - lo] = ramp[: s - lo][::-1]
        w[e - lo :] = ramp[: hi - e]
        total_w[lo:hi] += w
        correction[lo:hi] += w[:, None] * (pin - p[lo:hi])
        if joined[n]:
            s1, e1 = phases[n + 1]
            u = _spread(free[e:s1])[:, None]
            c0, c1 = pin - p[e - 1], p[s1:e1].mean(axis=0) - p[s1]
            total_w[e:s1] += 1.0
            correction[e:s1] += (1.0 - u) * c0 + u * c1
    scale = np.where(total_w > 1.0, 1.0 / np.maximum(total_w, 1e-12), 1.0)
    weight = np.minimum(total_w, 1.0)
    return p + correction * scale[:, None], weight


def _spread(free: np.ndarray) -> np.ndarray:
    """Progress in (0, 1) of a change spread over a run of frames: a smoothstep over the
    ``free`` frames that holds still on the others (on all frames if none is free)."""
    free = np.asarray(free, dtype=bool)
    if not free.any():
        free = np.ones_like(free)
    t = np.arange(1, int(free.sum()) + 1) / (int(free.sum()) + 1)
    out = np.zeros(len(free))
    out[free] = t * t * (3.0 - 2.0 * t)
    return np.maximum.accumulate(out)


def _contacts_per_leg(
    skeleton: Skeleton, legs: list[LegChain], contacts, F: int
) -> list[np.ndarray]:
    parents = skeleton.parents
    out = [np.zeros(F, dtype=bool) for _ in legs]
    if isinstance(contacts, Mapping):
        items = list(contacts.items())
    else:
        arr = np.asarray(contacts)
        if arr.ndim != 2 or arr.shape != (F, len(legs)):
            raise ShapeError(
                f"contacts must be a mapping joint name -> (F,) bool or an (F, {len(legs)}) "
                f"array in leg order, got shape {arr.shape} for F = {F}"
            )
        return [arr[:, i].astype(bool) for i in range(len(legs))]
    for name, c in items:
        c = np.asarray(c, dtype=bool).reshape(-1)
        if c.shape != (F,):
            raise ShapeError(f"contacts[{name!r}] must have shape ({F},), got {c.shape}")
        try:
            j = skeleton.index(name)
        except KeyError as exc:
            raise SkeletonMismatch(str(exc.args[0])) from None
        chain = {j}
        while parents[j] >= 0:
            j = int(parents[j])
            chain.add(j)
        for i, leg in enumerate(legs):
            if leg.ankle in chain:
                out[i] |= c
                break
        else:
            raise SkeletonMismatch(f"contact joint {name!r} is not at or below a leg's ankle")
    return out


def remove_foot_skating(
    motion: Motion,
    contacts,
    *,
    legs: list[LegChain] | None = None,
    blend_frames: int = DEFAULT_BLEND_FRAMES,
    carry_frames: int = 0,
    hold=None,
    soft_reach: float = 0.0,
) -> Motion:
    """Pin the feet during contact phases with two-bone leg IK.

    Parameters
    ----------
    motion : Motion
    contacts : mapping str -> (F,) bool, or (F, n_legs) bool array
        Contact flags. Keys are joint names at or below an ankle (``Foot_L``,
        ``Toes_L``...); the flags of every key on the same leg are OR-ed. An array is in
        the order of ``legs``.
    legs : list of LegChain, optional
        Default `find_leg_chains` of the motion's skeleton.
    blend_frames : int
        Frames of fade-in before and fade-out after each contact phase (``>= 0``).
    carry_frames : int
        Two phases of a leg at most this many frames apart are not faded between: the
        correction turns from one pin into the next over the whole swing (``>= 0``;
        0 fades around every phase).
    hold : like ``contacts``, optional
        Frames of each leg on which a carried correction must not change (contacts that
        are not pinned), so those feet do not slide.
    soft_reach : float
        `solve_two_bone`'s ``soft``: share of the leg's length over which straightening
        the leg is softened (0: pinned feet reach as far as the bones do).

    Returns
    -------
    Motion
        Same skeleton, frame time and translations; hip, knee and ankle rotations
        changed where a foot is pinned or fading.

    Raises
    ------
    SkeletonMismatch
        If the legs cannot be found or a contact key is not on a leg.
    ShapeError
        If the contact arrays do not have one flag per frame.
    """
    legs = _checked_legs(motion, legs, blend_frames, carry_frames)
    skel = motion.skeleton
    F = motion.n_frames
    per_leg = _contacts_per_leg(skel, legs, contacts, F)
    held = [None] * len(legs) if hold is None else _contacts_per_leg(skel, legs, hold, F)
    rotations = motion.rotations.copy()
    R_w, p_w = global_transforms(motion)
    changed = False
    for leg, contact, keep in zip(legs, per_leg, held, strict=True):
        if not contact.any():
            continue
        target, weight = _pin_targets(
            p_w[:, leg.ankle], contact, blend_frames, carry=carry_frames, hold=keep
        )
        frames = np.flatnonzero(weight > 0)
        if frames.size == 0:
            continue
        _pin_leg(rotations, leg, skel.parents, R_w, p_w, frames, target[frames], soft_reach)
        changed = True
    if not changed:
        log.debug("no contact frames: motion returned unchanged")
    return dataclasses.replace(motion, rotations=rotations)


def _checked_legs(motion, legs, blend_frames: int, carry_frames: int) -> list[LegChain]:
    """The legs to pin (default `find_leg_chains`), each a parent chain; options checked."""
    if not isinstance(motion, Motion):
        raise ShapeError(f"expected a Motion, got {type(motion).__name__}")
    if blend_frames < 0:
        raise ShapeError(f"blend_frames must be >= 0, got {blend_frames}")
    if carry_frames < 0:
        raise ShapeError(f"carry_frames must be >= 0, got {carry_frames}")
    skel = motion.skeleton
    if legs is None:
        legs = find_leg_chains(skel)
    if not legs:
        raise SkeletonMismatch(
            f"no hip-knee-ankle chains found in skeleton with joints {list(skel.names)}"
        )
    for leg in legs:
        if skel.parents[leg.ankle] != leg.knee or skel.parents[leg.knee] != leg.hip:
            raise SkeletonMismatch(f"leg {leg} is not a parent chain of the skeleton")
    return legs


def _knee_bend_axis(R_w: np.ndarray, p_w: np.ndarray, leg: LegChain) -> np.ndarray:
    """The knee's bend axis in the hip's frame, averaged over the bent frames, (3,).

    Used where the leg is straight; x when it is never bent.
    """
    h, k, a = leg.hip, leg.knee, leg.ankle
    u = p_w[:, h] - p_w[:, k]
    v = p_w[:, a] - p_w[:, k]
    cr, s = _normalise(np.cross(u, v))
    bent = s > 1e-3 * np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1)
    if bent.any():
        return np.einsum("fba,fb->fa", R_w[bent, h], cr[bent]).mean(axis=0)
    return np.array([1.0, 0.0, 0.0])


def _pin_leg(rotations, leg: LegChain, parents, R_w, p_w, frames, target, soft_reach: float):
    """Two-bone IK of one leg on ``frames``, its ankle to ``target`` (len(frames), 3).

    Writes the new local hip, knee and ankle rotations into ``rotations`` (F, J, 3), kept
    continuous over time; the ankle keeps its world orientation.
    """
    h, k, a = leg.hip, leg.knee, leg.ankle
    Rh, Rk, Ra = R_w[frames, h], R_w[frames, k], R_w[frames, a]
    bend_axis = np.einsum("fab,b->fa", Rh, _knee_bend_axis(R_w, p_w, leg))
    R_knee, R_hip = solve_two_bone(
        p_w[frames, h], p_w[frames, k], p_w[frames, a], target,
        bend_axis=bend_axis, soft=soft_reach,
    )
    Rh_new = R_hip @ Rh
    Rk_new = R_hip @ R_knee @ Rk
    par = parents[h]
    R_par = R_w[frames, par] if par >= 0 else np.broadcast_to(np.eye(3), Rh.shape)
    loc_h = np.swapaxes(R_par, -1, -2) @ Rh_new
    loc_k = np.swapaxes(Rh_new, -1, -2) @ Rk_new
    loc_a = np.swapaxes(Rk_new, -1, -2) @ Ra  # ankle keeps its world orientation
    for j, loc in ((h, loc_h), (k, loc_k), (a, loc_a)):
        e = rotations[:, j].copy()
        e[frames] = matrix_to_expmap(loc)
        rotations[:, j] = expmap_continuous(e)
