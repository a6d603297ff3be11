"""Reach of a candidate set (`app.style.reach`): range per factor, distance of a target."""

from __future__ import annotations

import numpy as np
import pytest

from app.style.inversion import predict_grid
from app.style.reach import DEFAULT_REACH_TOLERANCE, reach, reach_of
from app.style.vocabulary import ALPHA_RANGE


class Linear:
    """f(z) = (1 - alpha) e_i + alpha e_j: the reach is the candidates' segments."""

    def predict(self, Z):
        Z = np.asarray(Z)
        k = (Z.shape[1] - 7) // 2
        ei, ej, a = Z[:, 2 * k : 2 * k + 3], Z[:, 2 * k + 3 : 2 * k + 6], Z[:, -1:]
        return (1 - a) * ei + a * ej


C = np.zeros((3, 2))
E = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 2.0, 0.0]])


def test_a_target_inside_the_set_has_distance_zero():
    r = reach_of(Linear(), C, E, (1.0, 1.0, 0.0))  # alpha 0.5 between fragments 1 and 2
    assert r.distance < 1e-12 and r.reachable()
    np.testing.assert_allclose(r.nearest, (1.0, 1.0, 0.0), atol=1e-12)
    assert r.alpha == pytest.approx(0.5) and set(r.pair) == {1, 2}
    # extrapolation to alpha in [-0.25, 1.25] widens the box beyond the seeds
    np.testing.assert_allclose(r.minimum, (-0.5, -0.5, 0.0))
    np.testing.assert_allclose(r.maximum, (2.5, 2.5, 0.0))


def test_a_target_off_the_set_is_out_of_reach_by_its_exact_sampled_distance():
    grid = predict_grid(Linear(), C, E)
    r = reach(grid, (1.0, 0.0, 2.0))  # above the segment 0-1 by 2 in time
    assert r.distance == pytest.approx(2.0) and not r.reachable()
    brute = np.linalg.norm(grid.effort.reshape(-1, 3) - (1.0, 0.0, 2.0), axis=1).min()
    assert r.distance == pytest.approx(brute)
    np.testing.assert_allclose(r.clip((3.0, -3.0, 2.0)), (2.5, -0.5, 0.0))
    # inside the box is not enough: (1.5, 1.5) is in the box, 0.71 away from every segment
    assert reach(grid, (1.5, 1.5, 0.0)).distance == pytest.approx(np.sqrt(2) / 2)


@pytest.mark.realdata
@pytest.mark.slow
def test_bench_target_is_out_of_reach_for_walks(bandai_dir):
    """Walks in 8 styles, labelled by the simulated annotator; the bench target (2, -1, -1.5)
    (free, light, sustained) is far from everything their blends are predicted to reach,
    while the prediction of one of their blends is reached exactly."""
    from app.motion import bvh, pose
    from app.motion.interpolation import blend_motions
    from app.style.features import build_z, fit_content_basis
    from app.style.models import make_model
    from app.style.simulated import SimulatedAnnotator

    ann = SimulatedAnnotator(seed=0, noise_std=0.0)
    styles = ("normal", "happy", "sad", "angry", "proud", "old", "tired", "childish")
    walks = [
        bvh.parse((bandai_dir / f"dataset-1_walk_{s}_001.bvh").read_text()).slice(0, 120)
        for s in styles
    ]
    E_w = np.array([ann.rate_motion(s, m) for s, m in zip(styles, walks, strict=True)])
    feats = [pose.content_features(pose.encode(m)) for m in walks]
    C_w = fit_content_basis(feats, 3).transform(feats)
    rng = np.random.default_rng(0)
    pairs = np.array([rng.choice(len(walks), 2, replace=False) for _ in range(60)])
    alpha = rng.choice(np.linspace(*ALPHA_RANGE, 7), size=len(pairs))
    Eb = [ann.rate_motion(f"b{n}", blend_motions(walks[i], walks[j], a))
          for n, ((i, j), a) in enumerate(zip(pairs, alpha, strict=True))]
    model = make_model("krr", cv=5, random_state=0).fit(build_z(C_w, E_w, pairs, alpha), Eb)
    far = reach_of(model, C_w, E_w, (2.0, -1.0, -1.5))
    assert far.distance > 4 * DEFAULT_REACH_TOLERANCE and not far.reachable()
    assert np.all(far.minimum <= far.nearest) and np.all(far.nearest <= far.maximum)
    inside = model.predict(build_z(C_w, E_w, np.array([[0, 1]]), np.array([0.5])))[0]
    assert reach_of(model, C_w, E_w, inside).distance < 1e-9
