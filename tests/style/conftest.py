"""Synthetic style data shared by the style tests."""

from __future__ import annotations

import numpy as np
import pytest

from app.style.features import build_z


def synthetic_blends(n_seeds=30, n_blends=105, k=3, noise=0.1, seed=0, blend_seed=None):
    """Seeds with content coefficients C and Effort E, blends with a known smooth target.

    The true Effort of a blend is a smooth non-linear function of its z vector: a
    saturated, content-dependent bend of the linear interpolation.
    ``seed`` draws the seed fragments, ``blend_seed`` (default: ``seed``) the blends, so
    two calls with the same ``seed`` give new blends of the same fragments.
    """
    rng = np.random.default_rng(seed)
    C = rng.normal(size=(n_seeds, k))
    E = rng.uniform(-2.5, 2.5, size=(n_seeds, 3))
    if blend_seed is not None:
        rng = np.random.default_rng([seed, blend_seed])
    pairs = np.array([rng.choice(n_seeds, 2, replace=False) for _ in range(n_blends)])
    alpha = rng.uniform(-0.25, 1.25, n_blends)
    Z = build_z(C, E, pairs, alpha)
    Y = true_effort(Z, k) + noise * rng.normal(size=(n_blends, 3))
    return C, E, pairs, alpha, Z, Y


def true_effort(Z, k):
    ci, cj = Z[:, :k], Z[:, k : 2 * k]
    ei, ej, a = Z[:, 2 * k : 2 * k + 3], Z[:, 2 * k + 3 : 2 * k + 6], Z[:, -1:]
    lin = (1 - a) * ei + a * ej
    bend = 1.5 * np.sin(np.pi * a) * np.tanh(ci[:, :1] - cj[:, 1:2])
    return 3.0 * np.tanh((lin + bend) / 3.0) + 0.8 * np.cos(2.0 * a) * np.tanh(ci[:, 2:3])


@pytest.fixture(scope="session")
def blends():
    return synthetic_blends()
