import numpy as np
import pytest

from app.motion.errors import ShapeError
from app.style.features import (
    build_z,
    fit_content_basis,
    stack_fragments,
    time_normalise,
    z_layout,
)


def test_time_normalise_keeps_ends_and_is_linear():
    X = np.column_stack([np.arange(10.0), np.arange(10.0) ** 2])
    Y = time_normalise(X, 4)
    np.testing.assert_allclose(Y[0], X[0])
    np.testing.assert_allclose(Y[-1], X[-1])
    np.testing.assert_allclose(Y[:, 0], [0, 3, 6, 9])  # a linear column stays exact
    np.testing.assert_allclose(time_normalise(Y, 4), Y)
    assert time_normalise(np.ones((1, 3)), 5).shape == (5, 3)


def test_time_normalise_rejects_bad_input():
    with pytest.raises(ShapeError, match="n_frames must be an integer >= 2"):
        time_normalise(np.ones((3, 2)), 1)
    with pytest.raises(ShapeError, match="NaN"):
        time_normalise(np.array([[np.nan]]), 3)


def test_basis_is_orthonormal_deterministic_and_reconstructs():
    rng = np.random.default_rng(0)
    seqs = [rng.normal(size=(rng.integers(20, 60), 6)) for _ in range(12)]
    b = fit_content_basis(seqs, 3, n_frames=16)
    np.testing.assert_allclose(b.components @ b.components.T, np.eye(3), atol=1e-12)
    b2 = fit_content_basis(list(seqs), 3, n_frames=16)
    np.testing.assert_array_equal(b.components, b2.components)
    C = b.transform(seqs)
    assert C.shape == (12, 3)
    np.testing.assert_allclose(C.mean(0), 0, atol=1e-10)  # seeds are centred
    np.testing.assert_allclose(C.var(0, ddof=1), b.explained_variance, rtol=1e-10)
    # all components: exact reconstruction of the flattened fragments
    full = fit_content_basis(seqs, 12, n_frames=16)
    S = stack_fragments(seqs, 16)
    np.testing.assert_allclose(full.transform(seqs) @ full.components + full.mean, S, atol=1e-9)
    assert b.truncate(2).transform(seqs).shape == (12, 2)
    back = type(b).from_dict(b.to_dict())
    np.testing.assert_array_equal(back.transform(seqs), C)


def test_basis_errors_are_clear():
    seqs = [np.zeros((5, 3)), np.zeros((5, 3))]
    with pytest.raises(ShapeError, match="n_components must be an integer in 1..2"):
        fit_content_basis(seqs, 3)
    with pytest.raises(ShapeError, match="different feature widths"):
        fit_content_basis([np.zeros((5, 3)), np.zeros((5, 4))], 1)
    b = fit_content_basis(seqs, 1, n_frames=4)
    with pytest.raises(ShapeError, match="fitted on 3"):
        b.transform([np.zeros((5, 4))])


def test_z_layout_and_values():
    C = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    E = np.array([[0.1, 0.2, 0.3], [1.1, 1.2, 1.3], [2.1, 2.2, 2.3]])
    Z = build_z(C, E, np.array([[0, 2], [1, 0]]), [0.5, -0.25])
    lay = z_layout(2)
    assert Z.shape == (2, 11)
    np.testing.assert_array_equal(Z[0, lay["c_i"]], C[0])
    np.testing.assert_array_equal(Z[0, lay["c_j"]], C[2])
    np.testing.assert_array_equal(Z[1, lay["e_i"]], E[1])
    np.testing.assert_array_equal(Z[1, lay["e_j"]], E[0])
    np.testing.assert_array_equal(Z[:, -1], [0.5, -0.25])
    np.testing.assert_array_equal(Z[:, -7:-4], Z[:, lay["e_i"]])  # the fixed tail
    assert build_z(C, E, np.array([[0, 1]] * 3), 0.3)[:, -1].tolist() == [0.3] * 3


def test_build_z_errors():
    C, E = np.zeros((3, 2)), np.zeros((3, 3))
    with pytest.raises(ShapeError, match="pair indices must lie in 0..2"):
        build_z(C, E, np.array([[0, 3]]), 0.5)
    with pytest.raises(ShapeError, match=r"\(n, 2\) integer"):
        build_z(C, E, np.array([[0.0, 1.0]]), 0.5)
    with pytest.raises(ShapeError, match="same N"):
        build_z(C, np.zeros((2, 3)), np.array([[0, 1]]), 0.5)
