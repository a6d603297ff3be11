import numpy as np
import pytest

from app.motion.errors import ShapeError
from app.style.features import build_z
from app.style.inversion import invert_style, style_curves
from app.style.models import make_model


class Counting:
    """Wraps a model and records the number of rows of each predict call."""

    def __init__(self, model):
        self.model, self.calls = model, []

    def predict(self, Z):
        self.calls.append(len(Z))
        return self.model.predict(Z)


def _random_problem(seed, K=5, k=2, kind="krr"):
    rng = np.random.default_rng(seed)
    C = rng.normal(size=(K, k))
    E = rng.uniform(-3, 3, (K, 3))
    pairs = np.array([(i, j) for i in range(K) for j in range(K) if i != j])
    sel = pairs[rng.integers(0, len(pairs), 60)]
    alpha = rng.uniform(-0.25, 1.25, 60)
    Z = build_z(C, E, sel, alpha)
    Y = np.tanh(rng.normal(size=(3, Z.shape[1])) @ Z.T).T * 2 + rng.normal(0, 0.3, (60, 3))
    model = make_model(kind, cv=5).fit(Z, Y)
    return C, E, pairs, model, rng.uniform(-1.5, 1.5, 3)


def _brute_force(model, C, E, pairs, target, n=4001):
    a = np.linspace(-0.25, 1.25, n)
    best = (np.inf, None)
    for i, j in pairs:
        P = model.predict(build_z(C, E, np.tile([i, j], (n, 1)), a))
        d = np.linalg.norm(P - target, axis=1)
        q = int(d.argmin())
        if d[q] < best[0]:
            best = (float(d[q]), (int(i), int(j), float(a[q])))
    return best


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("kind", ["krr", "ridge", "svr"])
def test_finds_the_brute_force_optimum(seed, kind):
    C, E, pairs, model, target = _random_problem(seed, kind=kind)
    res = invert_style(model, target, C, E, n_alpha=31)
    best_d, _ = _brute_force(model, C, E, pairs, target)
    assert res.distance <= best_d + 1e-4
    # what it reports is what the model predicts there
    z = build_z(C, E, np.array([[res.k, res.l]]), res.alpha)
    np.testing.assert_allclose(model.predict(z)[0], res.predicted, atol=1e-10)
    assert res.distance == pytest.approx(np.linalg.norm(res.predicted - target))
    assert -0.25 <= res.alpha <= 1.25 and res.k != res.l


def test_one_vectorised_grid_call_and_runner_ups():
    C, E, pairs, model, target = _random_problem(11, K=6)
    counted = Counting(model)
    res = invert_style(counted, target, C, E, n_alpha=25, n_runner_ups=3)
    assert counted.calls[0] == 6 * 5 * 25  # every ordered pair x M alphas, one call
    assert all(c <= 4 for c in counted.calls[1:])  # then only small refinement calls
    assert len(res.runner_ups) == 3
    ds = [res.distance] + [c.distance for c in res.runner_ups]
    assert ds == sorted(ds)
    assert len({(c.k, c.l) for c in [res.best, *res.runner_ups]}) == 4


def test_exact_target_is_recovered():
    """A target the model produces at a known (pair, alpha) is found at distance ~0."""
    C, E, pairs, model, _ = _random_problem(3)
    target = model.predict(build_z(C, E, np.array([[1, 3]]), 0.6137))[0]
    res = invert_style(model, target, C, E)
    assert res.distance < 1e-4


def test_errors_and_curves():
    C, E, pairs, model, target = _random_problem(0)
    with pytest.raises(ShapeError, match="at least 2 candidate"):
        invert_style(model, target, C[:1], E[:1])
    with pytest.raises(ShapeError, match="target must be 3"):
        invert_style(model, [0, 1], C, E)
    cur = style_curves(model, C, E, np.array([[0, 1], [2, 3]]), n_alpha=11)
    assert cur["effort"].shape == (2, 11, 3)
    z = build_z(C, E, np.array([[2, 3]]), cur["alpha"][4])
    np.testing.assert_allclose(cur["effort"][1, 4], model.predict(z)[0])


class LinearInAlpha:
    """f(z) = (1 - alpha) e_k + alpha e_l: the style a pair reaches is a straight line."""

    def predict(self, Z):
        Z = np.asarray(Z)
        a = Z[:, -1:]
        e_k, e_l = Z[:, -7:-4], Z[:, -4:-1]
        return (1 - a) * e_k + a * e_l


def test_extrapolation_guard_prefers_interpolation_unless_it_costs_more():
    from app.style.inversion import EXTRAPOLATION_PENALTY, extrapolation_cost

    C = np.zeros((2, 1))
    E = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    # target at 1.2 on the line: plain eq. 12 extrapolates to alpha 1.2 (pair 0 -> 1)
    def excess(alpha):  # pair (1, 0) reaches the same line at 1 - alpha
        return max(-alpha, alpha - 1.0)

    plain = invert_style(LinearInAlpha(), [1.2, 0, 0], C, E)
    assert excess(plain.alpha) == pytest.approx(0.2, abs=1e-3) and plain.distance < 1e-3
    # guarded: 0.2 further is cheaper than the cost of the excess 0.2 (3.2 * 0.04 = 0.128)
    # only partly, so alpha settles where the extra distance balances the cost
    guarded = invert_style(
        LinearInAlpha(), [1.2, 0, 0], C, E, extrapolation_penalty=EXTRAPOLATION_PENALTY
    )
    x = excess(guarded.alpha)
    assert 0.0 < x < 0.2
    # minimum of (0.2 - x) + p x^2 at x = 1 / (2 p)
    assert x == pytest.approx(1 / (2 * EXTRAPOLATION_PENALTY), abs=2e-3)
    # the reported distance stays the distance to the target, without the cost
    assert guarded.distance == pytest.approx(np.linalg.norm(guarded.predicted - [1.2, 0, 0]))
    # a target inside [0, 1] is not affected
    inside = invert_style(LinearInAlpha(), [0.4, 0, 0], C, E, extrapolation_penalty=3.2)
    assert inside.distance < 1e-3 and 0 <= inside.alpha <= 1
    assert extrapolation_cost([-0.25, 0.5, 1.25], 3.2) == pytest.approx([0.2, 0, 0.2])
    with pytest.raises(ShapeError, match="extrapolation_penalty"):
        invert_style(LinearInAlpha(), [0, 0, 0], C, E, extrapolation_penalty=-1)
