"""A benchmark rater with known non-linear perception (benches only, never the product).

:mod:`app.style.simulated` rates a motion by a smooth function of three mean kinematic
descriptors; on space-time blends its ratings are 96-98 % linear in alpha, so a learner
cannot show on it whether it captures anything beyond linear interpolation. This rater
perceives a motion through effects a human observer plausibly has and that are *not*
linear in alpha, fixed here once, before any model was run against it:

1. **Weight is judged from peak, not mean, energy.** The strongest moments decide:
   ``P = 95th percentile over frames of the mass-weighted kinetic energy``, and how much
   they stand out, ``C = P / median energy`` (punctuated effort looks strong). Two takes
   blended with a time warp do not peak together, so a blend's peak and contrast are not
   the interpolation of its sources'.
2. **Perceived tempo is logarithmic in speed** (Weber-Fechner): Time reads ``log`` of the
   mean end-effector speed ``S``, not speed itself; and movement below a detection
   threshold is not seen, so a take that moves fast only briefly looks sudden: ``M = share
   of frames whose mean end-effector speed exceeds 0.084 body sizes / s`` (a smooth step of
   width 0.1 in log speed) counts against Time.
3. **Amplitude and timing interact.** A quick movement looks more sudden when it is large:
   with ``A`` the spatial extent of the end effectors (RMS distance from their mean
   position, relative to the body root) and ``x`` standardised logs, Time adds the product
   ``0.6 x_A (x_S - x_A)`` of amplitude and frequency (speed per extent).
4. **Flow is judged from jerk bursts.** Bound flow is seen in hesitations and corrections:
   ``B = share of frames whose jerk exceeds twice the take's own median jerk`` (a smooth
   step of width 0.1 in log jerk), with the mean jerk level ``J`` adding a little.
5. **Saturation near the scale's ends.** Each factor is ``3 tanh(1.6 u)``: the rater uses
   the ends of the scale readily and cannot go past them (then noise, then clipping to
   [-3, 3]), so differences among extreme takes compress.

With ``x_d = (log d - log ref_d) / scale_d`` (references: the geometric means and log
standard deviations of the descriptors over the 60 Bandai seed clips, walk, run, bow, bye,
guide x 12 styles, first 120 frames):

    flow   = 3 tanh(1.6 (-0.8 x_B - 0.4 x_J))
    weight = 3 tanh(1.6 (0.6 x_P + 0.6 x_C))
    time   = 3 tanh(1.6 (0.8 x_S - 0.5 x_M + 0.6 x_A (x_S - x_A)))

(the shares B and M are standardised as ``log(share + 0.02)``). On 100 Bandai blends of
walk, bow and bye x 12 styles, linear interpolation of the noise-free seed ratings explains
R^2 = 0.37 / 0.82 / 0.80 (flow / weight / time) of the noise-free blend ratings, against
0.91 / 0.97 / 0.97 for :mod:`app.style.simulated` on the same blends.

Sign convention as :mod:`app.style.simulated`: +3 is free Flow, strong Weight, sudden Time.

Like the existing rater it is deterministic, adds Gaussian noise seeded by the rater seed
and the item id (a test-retest repeat uses its own key, :meth:`NonlinearRater.retest`), and
does not change when the take is moved or turned about the vertical: positions are divided
by the body size, the horizontal trajectory of the body root is removed, and every
quantity is a norm of a time derivative or a rotation-invariant spread.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from app.motion.errors import ShapeError
from app.style.effort import (
    _derivatives,
    body_joints,
    body_root,
    body_size,
    default_masses,
    end_effectors,
)
from app.style.vocabulary import EFFORT_RANGE

__all__ = [
    "NONLINEAR_DESCRIPTOR_NAMES",
    "motion_nonlinear_descriptors",
    "NonlinearRater",
    "nonlinear_descriptors",
    "nonlinear_effort",
]

NONLINEAR_DESCRIPTOR_NAMES = (
    "peak_energy",
    "burst_share",
    "jerk",
    "speed",
    "amplitude",
    "peak_contrast",
    "moving_share",
)
#: Geometric means and log standard deviations of the descriptors over the 60 Bandai seed
#: clips (first 120 frames); the two shares are standardised on ``log(share + 0.02)``.
REF = np.array([2.8e-3, 0.083, 2.3, 0.084, 0.031, 4.7, 0.22])
LOG_SCALE = np.array([1.9, 0.78, 1.9, 1.2, 0.49, 1.25, 1.6])
SATURATION_GAIN = 1.6
BURST_RATIO = 2.0
BURST_WIDTH = 0.1
BURST_OFFSET = 0.02
MOVING_SPEED = 0.084
_TINY = 1e-12


def nonlinear_descriptors(positions, fps: float, parents, *, masses=None) -> np.ndarray:
    """The seven descriptors of :data:`NONLINEAR_DESCRIPTOR_NAMES` (7,) of one motion.

    Parameters
    ----------
    positions : (F, J, 3) array_like
        World joint positions, F >= 4.
    fps : float
    parents : (J,) array_like of int
    masses : (J,) array_like, optional
        Relative joint masses (default uniform); joints above the body root get none.
    """
    p = np.asarray(positions, dtype=np.float64)
    par = np.asarray(parents, dtype=np.int64)
    if p.ndim != 3 or p.shape[2] != 3 or p.shape[0] < 4:
        raise ShapeError(f"positions must have shape (F >= 4, J, 3), got {p.shape}")
    if par.shape != (p.shape[1],):
        raise ShapeError(f"parents must have shape ({p.shape[1]},), got {par.shape}")
    if not np.all(np.isfinite(p)) or not np.isfinite(fps) or fps <= 0:
        raise ShapeError("positions must be finite and fps finite and > 0")
    w = np.ones(p.shape[1]) if masses is None else np.asarray(masses, dtype=np.float64)
    w = np.where(body_joints(par), w, 0.0)
    if w.shape != (p.shape[1],) or w.sum() <= 0:
        raise ShapeError("the joints from the body root down need a positive mass")
    w = w / w.sum()
    size = body_size(p, par)
    if size <= 0:
        raise ShapeError("the skeleton has zero size (all joints coincide)")
    root_j = body_root(par)
    root = p[:, root_j]
    p = p - np.stack([root[:, 0], np.zeros(len(p)), root[:, 2]], axis=1)[:, None, :]
    p = p / size
    v, _a, j = _derivatives(p, float(fps))
    energy_t = 0.5 * (v**2).sum(-1) @ w  # (F,)
    jerk_t = np.linalg.norm(j, axis=-1) @ w  # (F,)
    leaves = end_effectors(par)
    speed = float(np.linalg.norm(v[:, leaves], axis=-1).mean())
    rel = p[:, leaves] - p[:, [root_j]]  # leaves relative to the body root (F, L, 3)
    amplitude = float(np.sqrt(((rel - rel.mean(0)) ** 2).sum(-1).mean()))
    log_j = np.log(np.maximum(jerk_t, _TINY))
    step = (log_j - np.median(log_j) - np.log(BURST_RATIO)) / BURST_WIDTH
    burst = float((0.5 * (1.0 + np.tanh(0.5 * step))).mean())
    peak = float(np.percentile(energy_t, 95))
    contrast = peak / max(float(np.median(energy_t)), _TINY)
    speed_t = np.linalg.norm(v[:, leaves], axis=-1).mean(1)  # (F,)
    move = (np.log(np.maximum(speed_t, _TINY)) - np.log(MOVING_SPEED)) / BURST_WIDTH
    moving = float((0.5 * (1.0 + np.tanh(0.5 * move))).mean())
    out = np.array([peak, burst, float(jerk_t.mean()), speed, amplitude, contrast, moving])
    return np.maximum(out, _TINY)


def _standardised(D) -> np.ndarray:
    D = np.atleast_2d(np.asarray(D, dtype=np.float64))
    if D.ndim != 2 or D.shape[1] != 7 or not np.all(np.isfinite(D)) or np.any(D < 0):
        raise ShapeError(f"descriptors must be non-negative and of shape (n, 7), got {D.shape}")
    D = D.copy()
    D[:, [1, 6]] = D[:, [1, 6]] + BURST_OFFSET
    return (np.log(np.maximum(D, _TINY)) - np.log(REF)) / LOG_SCALE


def nonlinear_effort(descriptors) -> np.ndarray:
    """The noise-free rating (n, 3) of :func:`nonlinear_descriptors` (n, 7) or (7,)."""
    x = _standardised(descriptors)
    xp, xb, xj, xs, xa, xc, xm = x.T
    u_flow = -0.8 * xb - 0.4 * xj
    u_weight = 0.6 * xp + 0.6 * xc
    u_time = 0.8 * xs - 0.5 * xm + 0.6 * xa * (xs - xa)
    u = np.stack([u_flow, u_weight, u_time], axis=1)
    return EFFORT_RANGE[1] * np.tanh(SATURATION_GAIN * u)


@dataclass(frozen=True)
class NonlinearRater:
    """Non-linear perception of kinematics plus seeded noise (see the module docstring).

    Same interface as :class:`app.style.simulated.SimulatedAnnotator` for motions, so
    :func:`app.style.simulated.label_items` accepts it.
    """

    seed: int = 0
    noise_std: float = 0.3
    bias: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gain: float = 1.0
    name: str = "nonlinear"

    def _noise(self, key: str) -> np.ndarray:
        k = zlib.crc32(str(key).encode("utf-8"))
        rng = np.random.default_rng([int(self.seed), k, 7])
        return rng.normal(0.0, self.noise_std, 3)

    def _rate(self, key: str, descriptors) -> np.ndarray:
        clean = nonlinear_effort(descriptors)[0]
        e = self.gain * clean + np.asarray(self.bias, dtype=np.float64) + self._noise(key)
        return np.clip(e, *EFFORT_RANGE)

    def rate_descriptors(self, item_id: str, descriptors) -> np.ndarray:
        """Rating (3,) of one item from its :func:`nonlinear_descriptors` (7,)."""
        return self._rate(item_id, descriptors)

    def rate_motion(self, item_id: str, motion) -> np.ndarray:
        """Rating (3,) of an :class:`app.motion.skeleton.Motion`."""
        return self.rate_descriptors(item_id, motion_nonlinear_descriptors(motion))

    def retest(self, item_id: str, descriptors) -> np.ndarray:
        """A second, independent rating of the same item (its test-retest repeat)."""
        return self._rate(f"{item_id}\x00retest", descriptors)


def motion_nonlinear_descriptors(motion) -> np.ndarray:
    """:func:`nonlinear_descriptors` of a Motion (forward kinematics, masses from names)."""
    from app.motion.kinematics import forward_kinematics

    sk = motion.skeleton
    return nonlinear_descriptors(
        forward_kinematics(motion), motion.fps, sk.parents, masses=default_masses(sk.names)
    )
