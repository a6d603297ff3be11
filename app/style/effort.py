"""Machine estimates of LMA Effort from kinematics (the paper's future work, sec. 9).

Three descriptors are computed from forward-kinematics joint positions:

- **Flow** from the mass-weighted mean jerk magnitude (third derivative of position);
- **Weight** from the mass-weighted mean kinetic energy ``1/2 sum_j m_j |v_j|^2``;
- **Time** from the mean acceleration magnitude of the end effectors (leaf joints).

Positions are divided by the body size (the summed lengths of the bones below the body
root, see :func:`body_size`) and differentiated in seconds, so the descriptors are comparable
across performers of different height and across frame rates; Savitzky-Golay derivatives
over about 0.25 s keep the finite differences from amplifying capture noise.

The descriptors do not change when the whole take, or only the body below a static helper
root such as Bandai's ``joint_Root``, is moved or turned about the vertical (y) axis: only
bones below the body root count towards the size (a helper-to-hips "bone" is the distance
of the hips from the origin, not a body part), joints above the body root carry no mass, and
every other term is a norm of a time derivative (a constant shift drops out, a constant yaw
turns the vectors without changing their length). A take whose root is the hips gives the
same descriptors as the same take under a static helper root.

The descriptors are mapped to [-3, 3] by :class:`EffortEstimator`: a per-factor linear
regression on log-descriptors fitted on expert labels when any exist, else a fixed
monotone default. Sign convention of the default (a fit on expert labels learns its own):
+3 is *free* Flow (low jerk), *strong* Weight (high energy) and *sudden* Time (high
acceleration). These values are always **machine estimates**: callers store them apart
from expert labels (``source = "machine"``) and never train the style models on them as
if an expert had given them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.signal import savgol_filter

from app.motion.errors import ShapeError
from app.style.vocabulary import EFFORT_RANGE

__all__ = [
    "DESCRIPTOR_NAMES",
    "ESTIMATE_SOURCE",
    "EffortEstimator",
    "body_joints",
    "body_root",
    "body_size",
    "default_masses",
    "end_effectors",
    "kinematic_descriptors",
    "motion_descriptors",
    "standardised_log_descriptors",
]

DESCRIPTOR_NAMES = ("jerk", "kinetic_energy", "end_effector_acceleration")
#: The label source every estimate carries.
ESTIMATE_SOURCE = "machine"
SMOOTHING_WINDOW_S = 0.25

# Relative segment masses by joint-name fragment (after de Leva 1996, rounded); a joint
# carries the mass of the segment it starts. First match wins; unmatched joints get
# _OTHER_MASS. Normalised to sum to one over the skeleton.
_MASS_TABLE = (
    ("head", 0.07),
    ("neck", 0.01),
    ("toe", 0.005),
    ("foot", 0.01),
    ("hand", 0.006),
    ("lowerarm", 0.016),
    ("forearm", 0.016),
    ("upperarm", 0.027),
    ("shoulder", 0.01),
    ("lowerleg", 0.043),
    ("shin", 0.043),
    ("knee", 0.043),
    ("upperleg", 0.14),
    ("thigh", 0.14),
    ("upleg", 0.14),
    ("chest", 0.16),
    ("spine", 0.14),
    ("hips", 0.11),
    ("pelvis", 0.11),
)
_OTHER_MASS = 0.01

# Default mapping: e = 3 * tanh(sign * (log d - log ref) / scale). References and scales are
# the geometric means and log standard deviations measured on 60 Bandai clips (walk, run,
# bow, bye, guide x 12 styles, first 4 s), so a typical corpus spreads over the scale:
# means (2.28, 1.11e-3, 0.491), log std (1.86, 2.18, 1.54); tests/style/test_effort.py
# re-measures them. Before the body size left out the helper-to-hips link (and the helper
# its mass) they were (1.66, 6.09e-4, 0.359) and (1.77, 2.06, 1.46).
DEFAULT_REF = np.array([2.3, 1.1e-3, 0.49])
DEFAULT_LOG_SCALE = np.array([1.9, 2.2, 1.5])
_DEFAULT_SIGN = np.array([-1.0, 1.0, 1.0])


def default_masses(names: Sequence[str]) -> np.ndarray:
    """Relative masses (J,) summing to one, guessed from joint names.

    Joints whose names match nothing (helpers such as a static ``joint_Root``) get a small
    share; an all-unknown skeleton gets uniform masses.
    """
    m = []
    for n in names:
        key = n.lower().replace("_", "").replace("-", "")
        m.append(next((v for frag, v in _MASS_TABLE if frag in key), _OTHER_MASS))
    w = np.asarray(m, dtype=np.float64)
    return w / w.sum()


def end_effectors(parents) -> np.ndarray:
    """Indices of leaf joints (joints no other joint has as parent)."""
    par = np.asarray(parents, dtype=np.int64)
    has_child = np.zeros(par.size, dtype=bool)
    has_child[par[par >= 0]] = True
    return np.flatnonzero(~has_child)


def body_root(parents) -> int:
    """Walking down from the root while a joint has one child, the first with two or more;
    the root itself for an unbranched chain (as :func:`app.motion.pose.body_root`)."""
    par = np.asarray(parents, dtype=np.int64)
    root = j = int(np.flatnonzero(par < 0)[0])
    while True:
        kids = np.flatnonzero(par == j)
        if len(kids) != 1:
            return j if len(kids) >= 2 else root
        j = int(kids[0])


def body_joints(parents) -> np.ndarray:
    """Mask (J,) of the body root and the joints below it.

    The joints it leaves out form the chain from the skeleton root down to the body root
    (helpers such as a static ``joint_Root`` above ``Hips``); none when the root is the body
    root.
    """
    par = np.asarray(parents, dtype=np.int64)
    above = np.zeros(par.size, dtype=bool)
    j = int(par[body_root(par)])
    while j >= 0:
        above[j] = True
        j = int(par[j])
    return ~above


def body_size(positions, parents) -> float:
    """Summed lengths of the bones below the body root (file units), median over frames.

    A bone joins a joint to its parent; bones whose child is the body root or above it are
    left out, so the distance of the hips from a helper root (which grows as the performer
    walks away from the origin) does not count.
    """
    p = np.asarray(positions, dtype=np.float64)
    par = np.asarray(parents, dtype=np.int64)
    below = body_joints(par)
    below[body_root(par)] = False
    lengths = np.linalg.norm(p[:, below] - p[:, par[below]], axis=-1)  # (F, bones)
    return float(np.median(lengths.sum(1)))


def _derivatives(p: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Velocity, acceleration and jerk (F, J, 3) of positions sampled at ``fps``.

    Savitzky-Golay derivatives (cubic fits over a window of about
    ``SMOOTHING_WINDOW_S`` seconds, at least 5 frames), so the smoothing covers the same
    time span whatever the frame rate. Shorter motions fit one cubic over all frames.
    """
    F = p.shape[0]
    half = max(2, int(round(0.5 * SMOOTHING_WINDOW_S * fps)))
    window = min(2 * half + 1, F if F % 2 else F - 1)
    dt = 1.0 / fps
    return tuple(
        savgol_filter(p, window, 3, deriv=d, delta=dt, axis=0, mode="interp") for d in (1, 2, 3)
    )


def kinematic_descriptors(
    positions, fps: float, parents, *, masses=None, body_frame: bool = True
) -> np.ndarray:
    """Jerk, kinetic energy and end-effector acceleration of one motion.

    Parameters
    ----------
    positions : (F, J, 3) array_like
        World joint positions (any length unit), F >= 4.
    fps : float
        Frames per second.
    parents : (J,) array_like of int
        Parent index of each joint, -1 for the root.
    masses : (J,) array_like, optional
        Relative joint masses; default uniform (use :func:`default_masses` for names).
        Joints above the body root (see :func:`body_joints`) get no mass whatever is given.
    body_frame : bool
        Subtract the horizontal trajectory of the body root (first joint with two or more
        children) before differentiating, so locomotion speed itself does not count as
        energy; vertical motion and limb motion remain.

    Returns
    -------
    (3,) float64, all > 0
        Mean mass-weighted jerk magnitude (body sizes / s^3), mean mass-weighted kinetic
        energy per unit mass (body sizes^2 / s^2) and mean end-effector acceleration
        magnitude (body sizes / s^2), in the order of :data:`DESCRIPTOR_NAMES`.
    """
    p = np.asarray(positions, dtype=np.float64)
    par = np.asarray(parents, dtype=np.int64)
    if p.ndim != 3 or p.shape[2] != 3 or p.shape[0] < 4:
        raise ShapeError(f"positions must have shape (F >= 4, J, 3), got {p.shape}")
    if par.shape != (p.shape[1],):
        raise ShapeError(f"parents must have shape ({p.shape[1]},), got {par.shape}")
    if not np.all(np.isfinite(p)):
        raise ShapeError("positions contain NaN or infinite values")
    if not np.isfinite(fps) or fps <= 0:
        raise ShapeError(f"fps must be finite and > 0, got {fps}")
    if masses is None:
        w = np.ones(p.shape[1])
    else:
        w = np.asarray(masses, dtype=np.float64)
        if w.shape != (p.shape[1],) or np.any(w < 0) or w.sum() <= 0:
            raise ShapeError(f"masses must be {p.shape[1]} non-negative numbers, not all zero")
    w = np.where(body_joints(par), w, 0.0)
    if w.sum() <= 0:
        raise ShapeError("the joints from the body root down have no mass")
    w = w / w.sum()
    size = body_size(p, par)
    if size <= 0:
        raise ShapeError("the skeleton has zero size (all joints coincide)")
    if body_frame:
        root = p[:, body_root(par)]
        p = p - np.stack([root[:, 0], np.zeros(len(p)), root[:, 2]], axis=1)[:, None, :]
    v, a, j = _derivatives(p / size, float(fps))
    jerk = float((np.linalg.norm(j, axis=-1) @ w).mean())
    energy = float((0.5 * (v**2).sum(-1) @ w).mean())
    leaves = end_effectors(par)
    accel = float(np.linalg.norm(a[:, leaves], axis=-1).mean())
    tiny = 1e-12
    return np.array([max(jerk, tiny), max(energy, tiny), max(accel, tiny)])


def motion_descriptors(motion) -> np.ndarray:
    """:func:`kinematic_descriptors` of an :class:`app.motion.skeleton.Motion`.

    Uses its forward-kinematics positions, its frame rate, and masses guessed from its
    joint names.
    """
    from app.motion.kinematics import forward_kinematics

    sk = motion.skeleton
    return kinematic_descriptors(
        forward_kinematics(motion), motion.fps, sk.parents, masses=default_masses(sk.names)
    )


def standardised_log_descriptors(D, *, log: bool = True) -> np.ndarray:
    """``(log d - log DEFAULT_REF) / DEFAULT_LOG_SCALE`` for descriptors (n, 3)."""
    X = np.log(_check_descriptors(D)) if log else np.asarray(D, dtype=np.float64)
    return (X - np.log(DEFAULT_REF)) / DEFAULT_LOG_SCALE


def _check_descriptors(D) -> np.ndarray:
    arr = np.atleast_2d(np.asarray(D, dtype=np.float64))
    if arr.ndim != 2 or arr.shape[1] != 3 or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ShapeError(
            f"descriptors must be positive finite numbers of shape (n, 3), got {arr.shape}"
        )
    return arr


@dataclass
class EffortEstimator:
    """Map kinematic descriptors to Effort estimates in [-3, 3].

    Unfitted, it uses a fixed monotone default per factor
    (``3 tanh(sign (log d - log ref) / scale)``). :meth:`fit` replaces it by a regression
    of each factor on the three log-descriptors (ridge, small penalty), fitted on expert
    labels; with fewer than ``min_labels`` items each factor uses only its own descriptor.

    Attributes
    ----------
    coef : (3, 3) float64 or None
        Row f holds the weights of factor f on the log-descriptors (None = default map).
    intercept : (3,) float64 or None
    n_labels : int
        Expert labels the mapping was fitted on (0 for the default).
    source : str
        Always ``"machine"``.
    """

    coef: np.ndarray | None = None
    intercept: np.ndarray | None = None
    n_labels: int = 0
    min_labels: int = 10
    ridge: float = 1e-2
    source: str = field(default=ESTIMATE_SOURCE, init=False)

    def fit(self, D, E) -> EffortEstimator:
        """Fit on descriptors ``D`` (n, 3) and expert Effort ``E`` (n, 3); returns self."""
        X = np.log(_check_descriptors(D))
        Y = np.asarray(E, dtype=np.float64)
        if Y.shape != X.shape:
            raise ShapeError(f"E must have shape {X.shape}, got {Y.shape}")
        if X.shape[0] < 2:
            raise ShapeError("need at least 2 labelled items to fit the Effort mapping")
        mu = X.mean(0)
        Xc = X - mu
        ym = Y.mean(0)
        coef = np.zeros((3, 3))
        for f in range(3):
            cols = [0, 1, 2] if X.shape[0] >= self.min_labels else [f]
            A = Xc[:, cols]
            coef[f, cols] = np.linalg.solve(
                A.T @ A + self.ridge * len(A) * np.eye(len(cols)), A.T @ (Y[:, f] - ym[f])
            )
        self.coef = coef
        self.intercept = ym - coef @ mu
        self.n_labels = int(X.shape[0])
        return self

    def predict(self, D) -> np.ndarray:
        """Effort estimates (n, 3) clipped to [-3, 3] for descriptors ``D`` (n, 3) or (3,)."""
        X = np.log(_check_descriptors(D))
        if self.coef is None:
            u = _DEFAULT_SIGN * standardised_log_descriptors(X, log=False)
            return EFFORT_RANGE[1] * np.tanh(u)
        return np.clip(X @ self.coef.T + self.intercept, *EFFORT_RANGE)
