"""A simulated LMA annotator: a stand-in for the expert in benchmarks, tests and the demo corpus.

It is **not** an expert and its ratings are not LMA judgements. It rates a motion by a
fixed, deterministic, non-linear function of its kinematics (the descriptors of
:mod:`app.style.effort`, standardised against its reference corpus; like them, the rating
does not change when the take is moved or turned about the vertical), then adds Gaussian
noise seeded by the annotator seed and the item id (so the same item always gets the same
rating, whatever order items are rated in), and clips to [-3, 3]:

    x = standardised log (jerk, kinetic energy, end-effector acceleration)
    flow   = 3 tanh(-0.9 x_jerk + 0.5 x_accel)       (jerky relative to its speed = bound)
    weight = 3 tanh( 0.9 x_energy - 0.3 x_jerk)      (energetic and smooth = strong)
    time   = 3 tanh( 1.0 x_accel + 0.2 x_accel^2 - 0.2)  (abrupt = sudden)

Because space-time interpolation changes timings as well as poses, the descriptors of a
blend, and hence its simulated rating, are a non-linear function of alpha and of the two
sources. A per-annotator ``bias`` (added) and ``gain`` (multiplied before clipping) let
tests simulate several experts who use the scale differently.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from app.style.effort import standardised_log_descriptors
from app.style.vocabulary import EFFORT_RANGE

__all__ = ["SimulatedAnnotator", "simulated_effort", "label_items"]



def simulated_effort(descriptors) -> np.ndarray:
    """The noise-free simulated rating (n, 3) of kinematic descriptors (n, 3) or (3,)."""
    x = standardised_log_descriptors(descriptors)
    xj, xe, xa = x[:, 0], x[:, 1], x[:, 2]
    flow = np.tanh(-0.9 * xj + 0.5 * xa)
    weight = np.tanh(0.9 * xe - 0.3 * xj)
    time = np.tanh(1.0 * xa + 0.2 * xa**2 - 0.2)
    return EFFORT_RANGE[1] * np.stack([flow, weight, time], axis=1)


@dataclass(frozen=True)
class SimulatedAnnotator:
    """Deterministic kinematic rating plus seeded noise.

    Attributes
    ----------
    seed : int
        Seed of the rating noise (combined with each item id).
    noise_std : float
        Standard deviation of the Gaussian rating noise, Effort units.
    bias : (3,) tuple of float
        Added to the noise-free rating (simulates an expert who rates high or low).
    gain : float
        Multiplies the noise-free rating (simulates an expert who uses less of the scale).
    name : str
        Annotator name stored with its labels.
    """

    seed: int = 0
    noise_std: float = 0.3
    bias: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gain: float = 1.0
    name: str = "simulated"

    def _noise(self, item_id: str) -> np.ndarray:
        key = zlib.crc32(str(item_id).encode("utf-8"))
        rng = np.random.default_rng([int(self.seed), key])
        return rng.normal(0.0, self.noise_std, 3)

    def rate_descriptors(self, item_id: str, descriptors) -> np.ndarray:
        """Rating (3,) of one item from its kinematic descriptors (3,)."""
        clean = simulated_effort(descriptors)[0]
        e = self.gain * clean + np.asarray(self.bias, dtype=np.float64) + self._noise(item_id)
        return np.clip(e, *EFFORT_RANGE)

    def rate_motion(self, item_id: str, motion) -> np.ndarray:
        """Rating (3,) of an :class:`app.motion.skeleton.Motion`."""
        from app.style.effort import motion_descriptors

        return self.rate_descriptors(item_id, motion_descriptors(motion))


def label_items(annotator: SimulatedAnnotator, motions: dict) -> list:
    """Simulated labels of motions by id: ``{id: Motion}`` -> list of ``LabelRow``."""
    from app.style.dataset import LabelRow

    rows = []
    for item_id, motion in motions.items():
        f, w, t = annotator.rate_motion(item_id, motion)
        rows.append(LabelRow(item_id, float(f), float(w), float(t), annotator=annotator.name))
    return rows
