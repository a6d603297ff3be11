"""A procedural articulated figure and the five-action phrase it performs.

The figure has 19 joints (a BVH hierarchy whose root, ``Hips``, carries the translation;
every other joint has three rotation channels in ``Zrotation Xrotation Yrotation`` order).
Lengths are in centimetres, up is +Y and the figure faces +Z. Its rest pose stands with
the arms hanging, so all local rotations zero is a neutral standing pose.

The phrase is five distinct actions, one after the other: ``step_forward``, ``wave``,
``bow``, ``reach_up`` and ``turn``. A :class:`PerformerStyle` changes how they are
performed: ``tempo`` scales the durations, ``amplitude`` the joint excursions and step
length, and ``smoothness`` the shape of each movement (1 is fluid, minimum-jerk and
sustained; 0 is abrupt with a small tremor, closer to bound and sudden). Legs are posed by
planar two-bone inverse kinematics so the feet stay flat on the ground (or lift in a
step); bone lengths are the skeleton's OFFSETs and therefore constant.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.motion import rotations
from app.motion.skeleton import Joint, Motion, Skeleton

__all__ = [
    "ACTIONS",
    "ANKLE_HEIGHT_CM",
    "FOOT_JOINTS",
    "PerformerStyle",
    "Phrase",
    "demo_skeleton",
    "perform_phrase",
]

ACTIONS = ("step_forward", "wave", "bow", "reach_up", "turn")
#: Base duration of each action in seconds, before the performer's tempo.
BASE_DURATION_S = {"step_forward": 1.4, "wave": 2.0, "bow": 1.6, "reach_up": 1.5, "turn": 1.4}

_ROOT_CHANNELS = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
_ROT_CHANNELS = ("Zrotation", "Xrotation", "Yrotation")

THIGH_CM = 42.0
SHIN_CM = 41.0
ANKLE_HEIGHT_CM = 6.0
HIP_DROP_CM = 6.0  # hip joints below the root
HIP_HALF_WIDTH_CM = 9.0
REST_ROOT_HEIGHT_CM = 93.0  # knees slightly bent at rest
TREMOR_HZ = 7.0

# name, parent name, offset, end site
_JOINTS: tuple[tuple[str, str | None, tuple[float, float, float], tuple | None], ...] = (
    ("Hips", None, (0.0, 0.0, 0.0), None),
    ("Spine", "Hips", (0.0, 10.0, 0.0), None),
    ("Chest", "Spine", (0.0, 18.0, 0.0), None),
    ("Neck", "Chest", (0.0, 20.0, 0.0), None),
    ("Head", "Neck", (0.0, 10.0, 0.0), (0.0, 18.0, 0.0)),
    ("LeftArm", "Chest", (17.0, 17.0, 0.0), None),
    ("LeftForeArm", "LeftArm", (0.0, -28.0, 0.0), None),
    ("LeftHand", "LeftForeArm", (0.0, -25.0, 0.0), (0.0, -9.0, 0.0)),
    ("RightArm", "Chest", (-17.0, 17.0, 0.0), None),
    ("RightForeArm", "RightArm", (0.0, -28.0, 0.0), None),
    ("RightHand", "RightForeArm", (0.0, -25.0, 0.0), (0.0, -9.0, 0.0)),
    ("LeftUpLeg", "Hips", (HIP_HALF_WIDTH_CM, -HIP_DROP_CM, 0.0), None),
    ("LeftLeg", "LeftUpLeg", (0.0, -THIGH_CM, 0.0), None),
    ("LeftFoot", "LeftLeg", (0.0, -SHIN_CM, 0.0), None),
    ("LeftToe", "LeftFoot", (0.0, -ANKLE_HEIGHT_CM, 13.0), (0.0, 0.0, 5.0)),
    ("RightUpLeg", "Hips", (-HIP_HALF_WIDTH_CM, -HIP_DROP_CM, 0.0), None),
    ("RightLeg", "RightUpLeg", (0.0, -THIGH_CM, 0.0), None),
    ("RightFoot", "RightLeg", (0.0, -SHIN_CM, 0.0), None),
    ("RightToe", "RightFoot", (0.0, -ANKLE_HEIGHT_CM, 13.0), (0.0, 0.0, 5.0)),
)
_NAMES = tuple(j[0] for j in _JOINTS)
FOOT_JOINTS = {"left": ("LeftFoot", "LeftToe"), "right": ("RightFoot", "RightToe")}


def demo_skeleton() -> Skeleton:
    """The demo figure's skeleton (19 joints, root ``Hips`` with six channels)."""
    joints = []
    for name, parent, offset, end_site in _JOINTS:
        joints.append(
            Joint(
                name=name,
                parent=-1 if parent is None else _NAMES.index(parent),
                offset=offset,
                channels=_ROOT_CHANNELS if parent is None else _ROT_CHANNELS,
                end_site=end_site,
            )
        )
    return Skeleton(tuple(joints))


@dataclass(frozen=True)
class PerformerStyle:
    """How one virtual performer moves.

    Parameters
    ----------
    tempo : float
        Duration multiplier (> 0); 1.3 is slower than 0.8.
    amplitude : float
        Scale of joint excursions and step length (> 0), about 0.6 to 1.3.
    smoothness : float
        In [0, 1]: 1 is fluid (minimum-jerk timing), 0 abrupt (steep timing + tremor).
    seed : int
        Seed of the small per-action duration jitter.
    """

    tempo: float = 1.0
    amplitude: float = 1.0
    smoothness: float = 0.5
    seed: int = 0

    def __post_init__(self) -> None:
        if not (self.tempo > 0 and np.isfinite(self.tempo)):
            raise ValueError(f"tempo must be finite and > 0, got {self.tempo}")
        if not (self.amplitude > 0 and np.isfinite(self.amplitude)):
            raise ValueError(f"amplitude must be finite and > 0, got {self.amplitude}")
        if not 0.0 <= self.smoothness <= 1.0:
            raise ValueError(f"smoothness must be in [0, 1], got {self.smoothness}")


@dataclass(frozen=True)
class Phrase:
    """A performed phrase: the motion and the frame range of each action.

    ``segments`` holds ``(start, end, action)`` with ``end`` exclusive, contiguous and
    covering the whole motion in :data:`ACTIONS` order.
    """

    motion: Motion
    segments: tuple[tuple[int, int, str], ...]


def _profile(s: np.ndarray, smoothness: float) -> np.ndarray:
    """Monotone timing profile 0 -> 1 on s in [0, 1]: minimum-jerk mixed with a steep sigmoid."""
    s = np.clip(s, 0.0, 1.0)
    minjerk = s**3 * (10.0 - 15.0 * s + 6.0 * s * s)
    k = 18.0
    lo, hi = 1.0 / (1.0 + np.exp(k / 2.0)), 1.0 / (1.0 + np.exp(-k / 2.0))
    steep = (1.0 / (1.0 + np.exp(-k * (s - 0.5))) - lo) / (hi - lo)
    return smoothness * minjerk + (1.0 - smoothness) * steep


def _envelope(s: np.ndarray, smoothness: float, rise: float = 0.35) -> np.ndarray:
    """0 -> 1 -> 0 over s in [0, 1]: rise, hold, return."""
    up = _profile(s / rise, smoothness)
    down = _profile((1.0 - s) / rise, smoothness)
    return np.minimum(up, down)


class _Pose:
    """Per-frame Euler angles (degrees, ZXY per joint) and the root/feet trajectories."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.euler = np.zeros((n, len(_NAMES), 3))  # columns: Z, X, Y (channel order)
        self.root = np.zeros((n, 3))
        self.root[:, 1] = REST_ROOT_HEIGHT_CM
        self.yaw = np.zeros(n)  # degrees about +Y
        # feet in the body (yaw) frame relative to the root's ground point: (z, lift)
        self.foot_z = {"left": np.zeros(n), "right": np.zeros(n)}
        self.lift = {"left": np.zeros(n), "right": np.zeros(n)}

    def add(self, joint: str, axis: str, degrees: np.ndarray) -> None:
        self.euler[:, _NAMES.index(joint), "ZXY".index(axis)] += degrees


def _segment_actions(style: PerformerStyle, fps: float) -> list[tuple[int, int, str]]:
    rng = np.random.default_rng(style.seed)
    jitter = rng.uniform(0.9, 1.1, size=len(ACTIONS))
    segments, start = [], 0
    for action, j in zip(ACTIONS, jitter, strict=True):
        n = max(8, int(round(BASE_DURATION_S[action] * style.tempo * j * fps)))
        segments.append((start, start + n, action))
        start += n
    return segments


def _fill_action(pose: _Pose, sl: slice, action: str, style: PerformerStyle, state: dict) -> None:
    n = sl.stop - sl.start
    s = np.linspace(0.0, 1.0, n)
    a, sm = style.amplitude, style.smoothness
    env = _envelope(s, sm)
    prog = _profile(s, sm)
    idx = np.arange(sl.start, sl.stop)

    def add(joint: str, axis: str, deg: np.ndarray) -> None:
        full = np.zeros(pose.n)
        full[idx] = deg
        pose.add(joint, axis, full)

    z0, yaw0 = state["z"], state["yaw"]
    pose.root[idx, 2] = z0
    pose.yaw[idx] = yaw0
    if action == "step_forward":
        length = 32.0 * a
        first = _profile(s / 0.5, sm)  # the right foot moves in the first half
        second = _profile((s - 0.5) / 0.5, sm)  # the left foot joins in the second half
        pose.foot_z["right"][idx] = length * first
        pose.foot_z["left"][idx] = length * second
        pose.lift["right"][idx] = 7.0 * a * np.sin(np.pi * np.clip(s / 0.5, 0, 1))
        pose.lift["left"][idx] = 7.0 * a * np.sin(np.pi * np.clip((s - 0.5) / 0.5, 0, 1))
        root_z = length * prog
        pose.root[idx, 2] = z0 + root_z
        # feet targets are relative to the root's ground point: subtract its progress
        pose.foot_z["right"][idx] -= root_z
        pose.foot_z["left"][idx] -= root_z
        pose.root[idx, 1] -= 2.5 * a * np.sin(np.pi * s)
        swing = 14.0 * a * np.sin(2.0 * np.pi * s)
        add("LeftArm", "X", -swing)
        add("RightArm", "X", swing)
        state["z"] = z0 + length
    elif action == "wave":
        add("RightArm", "Z", -min(150.0, 120.0 + 30.0 * a) * env)
        add("RightForeArm", "Z", -30.0 * env)
        hold = _envelope(s, sm, rise=0.3)
        add("RightForeArm", "Z", 25.0 * a * np.sin(2.0 * np.pi * 3.0 * s) * hold)
        add("Head", "Z", -8.0 * a * env)
        add("LeftArm", "Z", 4.0 * env)
    elif action == "bow":
        add("Spine", "X", 22.0 * a * env)
        add("Chest", "X", 20.0 * a * env)
        add("Neck", "X", 12.0 * a * env)
        add("LeftArm", "X", -10.0 * a * env)
        add("RightArm", "X", -10.0 * a * env)
        back = 5.0 * a * env  # the hips sit back; the feet stay where they are
        pose.root[idx, 2] -= back
        pose.foot_z["left"][idx] += back
        pose.foot_z["right"][idx] += back
        pose.root[idx, 1] -= 2.0 * a * env
    elif action == "reach_up":
        lift = min(172.0, 160.0 * a) * env
        add("LeftArm", "X", -lift)
        add("RightArm", "X", -lift)
        add("LeftForeArm", "X", -10.0 * env)
        add("RightForeArm", "X", -10.0 * env)
        add("Spine", "X", -6.0 * a * env)
        add("Head", "X", -15.0 * a * env)
    elif action == "turn":
        pose.yaw[idx] = yaw0 + 90.0 * a * prog
        add("LeftArm", "Z", 15.0 * a * env)
        add("RightArm", "Z", -15.0 * a * env)
        add("Head", "Y", 15.0 * a * env)
        pose.root[idx, 1] -= 2.0 * a * env
        state["yaw"] = yaw0 + 90.0 * a
    else:  # pragma: no cover - ACTIONS is closed
        raise ValueError(f"unknown action {action!r}")


def _leg_ik(pose: _Pose) -> None:
    """Pose both legs so each ankle reaches its target with the foot flat (sagittal plane)."""
    for side in ("left", "right"):
        up, knee, foot = (f"{side.capitalize()}{j}" for j in ("UpLeg", "Leg", "Foot"))
        # hip joint and ankle target in the body frame (origin at the root's ground point)
        hip_y = pose.root[:, 1] - HIP_DROP_CM
        ankle_y = ANKLE_HEIGHT_CM + pose.lift[side]
        dy = ankle_y - hip_y  # negative: the ankle is below the hip
        dz = pose.foot_z[side]
        dist = np.sqrt(dy * dy + dz * dz)
        dist = np.minimum(dist, 0.9995 * (THIGH_CM + SHIN_CM))
        cos_knee = (THIGH_CM**2 + SHIN_CM**2 - dist**2) / (2 * THIGH_CM * SHIN_CM)
        knee_flex = np.pi - np.arccos(np.clip(cos_knee, -1.0, 1.0))
        line = np.arctan2(-dz, -dy)  # X rotation aiming a (0, -1, 0) bone at (dy, dz)
        cos_beta = (THIGH_CM**2 + dist**2 - SHIN_CM**2) / (2 * THIGH_CM * dist)
        beta = np.arccos(np.clip(cos_beta, -1.0, 1.0))
        thigh = line - beta  # knee forward of the hip-ankle line
        pose.add(up, "X", np.degrees(thigh))
        pose.add(knee, "X", np.degrees(knee_flex))
        pose.add(foot, "X", -np.degrees(thigh + knee_flex))


def _tremor(pose: _Pose, style: PerformerStyle, fps: float) -> None:
    amp = 2.5 * (1.0 - style.smoothness) * style.amplitude
    if amp <= 0:
        return
    t = np.arange(pose.n) / fps
    for k, joint in enumerate(("LeftForeArm", "RightForeArm", "Chest", "Head")):
        phase = 0.7 * k + 0.31 * style.seed
        pose.add(joint, "X", amp * np.sin(2.0 * np.pi * TREMOR_HZ * t + phase))


def perform_phrase(style: PerformerStyle, *, fps: float = 30.0) -> Phrase:
    """The figure performing the five actions in the given style.

    Parameters
    ----------
    style : PerformerStyle
    fps : float
        Frames per second (> 0).

    Returns
    -------
    Phrase
        The motion (root translation in cm, local exponential maps) and the action
        segments. Deterministic for a given ``style`` and ``fps``.
    """
    if not (fps > 0 and np.isfinite(fps)):
        raise ValueError(f"fps must be finite and > 0, got {fps}")
    segments = _segment_actions(style, fps)
    n = segments[-1][1]
    pose = _Pose(n)
    pose.add("LeftArm", "Z", np.full(n, 5.0))
    pose.add("RightArm", "Z", np.full(n, -5.0))
    state = {"z": 0.0, "yaw": 0.0}
    for start, end, action in segments:
        _fill_action(pose, slice(start, end), action, style, state)
    _leg_ik(pose)
    _tremor(pose, style, fps)
    pose.add("Hips", "Y", pose.yaw)

    skeleton = demo_skeleton()
    J = skeleton.n_joints
    euler = np.radians(pose.euler)  # (F, J, 3) in Z, X, Y order
    rot = rotations.euler_to_expmap(euler.reshape(-1, 3), "ZXY").reshape(n, J, 3)
    rot = rotations.expmap_continuous(rot)
    trans = np.broadcast_to(skeleton.offsets, (n, J, 3)).copy()
    trans[:, 0, :] = pose.root
    motion = Motion(skeleton, 1.0 / fps, rot, trans)
    return Phrase(motion=motion, segments=tuple(segments))
