"""Twelve virtual performers x five actions: the demo corpus.

Each performer is a :class:`~app.demo.figure.PerformerStyle` from a fixed table chosen to
span slow/fast, small/large and fluid/abrupt; the corpus is the same on every machine.
:func:`figure_quality` checks what the generator promises (constant bone lengths, feet on
the ground), on a motion re-read from its BVH text if wanted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.demo.figure import ACTIONS, FOOT_JOINTS, PerformerStyle, perform_phrase
from app.motion import bvh
from app.motion.kinematics import forward_kinematics
from app.motion.skeleton import Motion

__all__ = ["N_PERFORMERS", "PERFORMERS", "DemoTake", "demo_corpus", "figure_quality"]

# (tempo, amplitude, smoothness): spread so every factor varies independently
_STYLE_TABLE = (
    (0.80, 1.20, 0.90),
    (1.30, 0.70, 0.20),
    (1.00, 1.00, 0.60),
    (0.90, 0.85, 0.10),
    (1.20, 1.15, 0.80),
    (0.75, 0.90, 0.40),
    (1.10, 0.65, 1.00),
    (1.35, 1.05, 0.30),
    (0.85, 1.25, 0.50),
    (1.00, 0.75, 0.70),
    (1.25, 0.95, 0.00),
    (0.95, 1.10, 0.55),
)
N_PERFORMERS = len(_STYLE_TABLE)
PERFORMERS: tuple[tuple[str, PerformerStyle], ...] = tuple(
    (f"performer-{k + 1:02d}", PerformerStyle(tempo=t, amplitude=a, smoothness=s, seed=k))
    for k, (t, a, s) in enumerate(_STYLE_TABLE)
)


@dataclass(frozen=True)
class DemoTake:
    """One performer's take: its BVH text, the parsed motion and the five fragments."""

    name: str
    performer: str
    description: str
    style: PerformerStyle
    motion: Motion
    bvh_text: str
    fragments: tuple[tuple[int, int, str], ...]  # (start, end exclusive, action)


def _describe(style: PerformerStyle) -> str:
    pace = "slow" if style.tempo > 1.1 else "quick" if style.tempo < 0.9 else "moderate"
    size = "large" if style.amplitude > 1.05 else "small" if style.amplitude < 0.85 else "medium"
    feel = "fluid" if style.smoothness >= 0.65 else "abrupt" if style.smoothness <= 0.35 else "even"
    return (
        f"Demo figure: {', '.join(a.replace('_', ' ') for a in ACTIONS)}; "
        f"{pace}, {size}, {feel} (tempo {style.tempo:.2f}, amplitude {style.amplitude:.2f}, "
        f"smoothness {style.smoothness:.2f})"
    )


def demo_corpus(*, fps: float = 30.0, n_performers: int = N_PERFORMERS) -> list[DemoTake]:
    """Generate the demo takes (deterministic).

    Parameters
    ----------
    fps : float
        Frame rate of the takes (> 0).
    n_performers : int
        How many of the twelve performers, in table order (1..12).

    Returns
    -------
    list of DemoTake
        ``motion`` is re-parsed from ``bvh_text``, so it is exactly what a reader of the
        stored file gets.
    """
    if not 1 <= n_performers <= N_PERFORMERS:
        raise ValueError(f"n_performers must be in [1, {N_PERFORMERS}], got {n_performers}")
    takes = []
    for name, style in PERFORMERS[:n_performers]:
        phrase = perform_phrase(style, fps=fps)
        text = bvh.dumps(phrase.motion)
        takes.append(
            DemoTake(
                name=f"demo phrase {name}",
                performer=name,
                description=_describe(style),
                style=style,
                motion=bvh.parse(text),
                bvh_text=text,
                fragments=phrase.segments,
            )
        )
    return takes


def figure_quality(motion: Motion) -> dict[str, float]:
    """Bone-length constancy and foot-ground contact of a demo-figure motion.

    Parameters
    ----------
    motion : Motion
        A motion on the demo skeleton (:func:`app.demo.figure.demo_skeleton`).

    Returns
    -------
    dict
        ``bone_length_error_cm``: largest deviation of any bone's length from its OFFSET
        norm over all frames; ``min_foot_height_cm``: lowest foot point (negative would be
        below the ground); ``max_support_height_cm``: over frames, the height of the lower
        foot (0 when a foot is always on the ground); ``max_foot_height_cm``.
    """
    skel = motion.skeleton
    p = forward_kinematics(motion)  # (F, J, 3)
    child = np.arange(1, skel.n_joints)
    bones = np.linalg.norm(p[:, child] - p[:, skel.parents[child]], axis=-1)
    rest = np.linalg.norm(skel.offsets[child], axis=-1)
    feet = {
        side: [skel.index(name) for name in names] for side, names in FOOT_JOINTS.items()
    }
    low = {side: p[:, idx, 1].min(axis=1) for side, idx in feet.items()}  # (F,) per side
    support = np.minimum(low["left"], low["right"])
    all_feet = np.concatenate([p[:, idx, 1] for idx in feet.values()], axis=1)
    return {
        "bone_length_error_cm": float(np.abs(bones - rest).max()),
        "min_foot_height_cm": float(all_feet.min()),
        "max_support_height_cm": float(support.max()),
        "max_foot_height_cm": float(all_feet.max()),
    }
