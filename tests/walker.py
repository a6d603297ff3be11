"""A procedural walker on the demo figure's skeleton, for gait tests.

The figure faces +Z. Each foot alternates a stance phase (planted, flat, ``duty`` of the
stride) and a swing phase (minimum-jerk travel to its next landing point, lifted by up to
``lift_cm``); the right foot runs half a stride behind the left. The body root moves at
the constant speed that carries it one stride length per stride, and the legs are posed
by planar two-bone inverse kinematics so the feet follow their paths exactly. With
``step_cm=0`` the figure marks time on the spot (feet lift and land, no progress).

The left foot's heel strikes fall at ``lead_in_s + (k + 0.25) * period_s``, the right
foot's half a period later (:func:`walker_strikes` gives the frames).
"""

from __future__ import annotations

import numpy as np

from app.demo.figure import ANKLE_HEIGHT_CM, HIP_DROP_CM, SHIN_CM, THIGH_CM, demo_skeleton
from app.motion.skeleton import Motion

ROOT_HEIGHT_CM = ANKLE_HEIGHT_CM + HIP_DROP_CM + 76.0
LEFT_PHASE_OFFSET = 0.25  # the left foot's first heel strike, as a fraction of the period


def _min_jerk(s: np.ndarray) -> np.ndarray:
    return s**3 * (10 - 15 * s + 6 * s**2)


def _foot_path(t: np.ndarray, period: float, offset: float, step: float, duty: float,
               lift: float, speed: float) -> tuple[np.ndarray, np.ndarray]:
    """(z, height above the ankle's rest height) of one foot at times ``t``."""
    stride = 2.0 * step
    phase = t / period - offset  # 0 at a heel strike
    k = np.floor(phase)
    f = phase - k
    land = speed * (k * period + offset * period) + 0.5 * duty * stride  # z of strike k
    z = np.where(
        f < duty,
        land,
        land + stride * _min_jerk(np.clip((f - duty) / (1 - duty), 0, 1)),
    )
    s = np.clip((f - duty) / (1 - duty), 0, 1)
    y = np.where(f < duty, 0.0, lift * np.sin(np.pi * s))
    return z, y


def _leg_angles(dz: np.ndarray, dy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hip and knee X rotations (radians) putting the ankle at (dz, dy) from the hip."""
    r = np.minimum(np.hypot(dz, dy), THIGH_CM + SHIN_CM - 1e-6)
    cos_knee = (THIGH_CM**2 + SHIN_CM**2 - r**2) / (2 * THIGH_CM * SHIN_CM)
    knee = np.pi - np.arccos(np.clip(cos_knee, -1, 1))  # flexion, bends the shin back
    alpha = np.arctan2(dz, -dy)  # direction of the ankle from straight down, forward +
    cos_b = (THIGH_CM**2 + r**2 - SHIN_CM**2) / (2 * THIGH_CM * r)
    beta = np.arccos(np.clip(cos_b, -1, 1))
    hip_flexion = alpha + beta
    # a rotation of -phi about X swings (0, -1, 0) forward to (0, -cos phi, sin phi)
    return -hip_flexion, knee


def walker(
    *,
    n_strides: float = 6.0,
    period_s: float = 1.2,
    step_cm: float = 35.0,
    duty: float = 0.6,
    lift_cm: float = 8.0,
    fps: float = 30.0,
    lead_in_s: float = 0.0,
) -> Motion:
    """A walk of ``n_strides`` strides of ``period_s`` seconds, ``step_cm`` per step.

    ``lead_in_s`` seconds of standing (both feet planted) come first.
    """
    skel = demo_skeleton()
    n_walk = int(round(n_strides * period_s * fps))
    n_lead = int(round(lead_in_s * fps))
    F = n_lead + n_walk
    t = np.maximum(np.arange(F) / fps - lead_in_s, 0.0)
    speed = 2.0 * step_cm / period_s
    rot = np.zeros((F, skel.n_joints, 3))
    tra = np.broadcast_to(skel.offsets, (F, skel.n_joints, 3)).copy()
    root_z = speed * t
    tra[:, 0] = np.stack([np.zeros(F), np.full(F, ROOT_HEIGHT_CM), root_z], axis=1)
    hip_y = ROOT_HEIGHT_CM - HIP_DROP_CM
    for side, offset in (("Left", LEFT_PHASE_OFFSET), ("Right", LEFT_PHASE_OFFSET + 0.5)):
        # before the walk starts, hold the pose of its first frame
        z, y = _foot_path(t, period_s, offset, step_cm, duty,
                          lift_cm, speed)
        if n_lead:
            z[:n_lead], y[:n_lead] = z[n_lead], 0.0
        dz = z - root_z
        dy = (ANKLE_HEIGHT_CM + y) - hip_y
        hip, knee = _leg_angles(dz, dy)
        rot[:, skel.index(f"{side}UpLeg"), 0] = hip
        rot[:, skel.index(f"{side}Leg"), 0] = knee
        rot[:, skel.index(f"{side}Foot"), 0] = -(hip + knee)  # keep the foot flat
    return Motion(skel, 1.0 / fps, rot, tra)


def standing(*, seconds: float = 4.0, fps: float = 30.0, sway_cm: float = 3.0) -> Motion:
    """The figure standing, its body swaying gently over planted feet."""
    skel = demo_skeleton()
    F = int(round(seconds * fps))
    t = np.arange(F) / fps
    rot = np.zeros((F, skel.n_joints, 3))
    tra = np.broadcast_to(skel.offsets, (F, skel.n_joints, 3)).copy()
    tra[:, 0] = np.stack([np.zeros(F), np.full(F, ROOT_HEIGHT_CM),
                          sway_cm * np.sin(2 * np.pi * 0.4 * t)], axis=1)
    hip_y = ROOT_HEIGHT_CM - HIP_DROP_CM
    for side in ("Left", "Right"):
        hip, knee = _leg_angles(-tra[:, 0, 2], np.full(F, ANKLE_HEIGHT_CM - hip_y))
        rot[:, skel.index(f"{side}UpLeg"), 0] = hip
        rot[:, skel.index(f"{side}Leg"), 0] = knee
        rot[:, skel.index(f"{side}Foot"), 0] = -(hip + knee)
    return Motion(skel, 1.0 / fps, rot, tra)


def walker_strikes(motion: Motion, *, period_s: float = 1.2, lead_in_s: float = 0.0,
                   side: str = "left") -> list[int]:
    """Frames at which ``side``'s heel strikes in :func:`walker` (first frame at or after)."""
    offset = LEFT_PHASE_OFFSET + (0.0 if side == "left" else 0.5)
    out = []
    k = 0
    while True:
        t = lead_in_s + (k + offset) * period_s
        f = int(np.ceil(t * motion.fps - 1e-9))
        if f >= motion.n_frames:
            return out
        out.append(f)
        k += 1
