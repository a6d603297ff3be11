import io

import joblib
import numpy as np
import pytest

from app.folders.artifacts import load_artifact_path, save_artifact_path
from app.style.artifacts import (
    FORMAT,
    ArtifactError,
    load_artifact,
    save_artifact,
    train_artifact,
)
from app.style.features import fit_content_basis
from app.style.model_design import TrainingDataError


def _training(seed=0, n=40):
    rng = np.random.default_rng(seed)
    seqs = [rng.normal(size=(rng.integers(20, 40), 6)) for _ in range(8)]
    basis = fit_content_basis(seqs, 2, n_frames=8)
    C = basis.transform(seqs)
    E_seed = rng.uniform(-2, 2, (8, 3))
    pairs = np.array([rng.choice(8, 2, replace=False) for _ in range(n)])
    alpha = rng.uniform(-0.25, 1.25, n)
    Z = np.hstack([C[pairs[:, 0]], C[pairs[:, 1]], E_seed[pairs[:, 0]], E_seed[pairs[:, 1]],
                   alpha[:, None]])  # fmt: skip
    E = np.tanh(Z[:, :3]) + 0.1 * rng.normal(size=(n, 3))
    ids = [f"f{k}" for k in range(8)]
    return Z, E, [f"b{k}" for k in range(n)], basis, ids, C, E_seed


@pytest.mark.parametrize("kind", ["linear", "ridge", "krr", "svr"])
def test_round_trip_predicts_the_same(kind, tmp_path):
    Z, E, labels, basis, ids, C, E_seed = _training()
    art = train_artifact(Z, E, labels, kind=kind, basis=basis, fragment_ids=ids, C=C,
                         E_seed=E_seed, cv=5)  # fmt: skip
    back = load_artifact(save_artifact(art))
    np.testing.assert_array_equal(back.predict_z(Z), art.predict_z(Z))
    assert back.kind == kind and back.label_ids == labels
    assert set(back.cv_scores) == {"flow", "weight", "time", "mean"}
    meta = back.metadata()
    assert meta["format"] == FORMAT and meta["n_labels"] == 40
    assert meta["versions"]["scikit-learn"] and meta["n_components"] == 2
    e = back.predict_pair("f1", "f2", 0.3)
    z = np.hstack([C[1], C[2], E_seed[1], E_seed[2], 0.3])
    np.testing.assert_allclose(e, art.predict_z(z)[0])
    path = save_artifact_path(art, tmp_path / "m.joblib")
    np.testing.assert_array_equal(load_artifact_path(path).predict_z(Z[:3]), art.predict_z(Z[:3]))


def test_curve_and_inversion_through_the_artifact():
    Z, E, labels, basis, ids, C, E_seed = _training()
    art = train_artifact(Z, E, labels, kind="krr", basis=basis, fragment_ids=ids, C=C,
                         E_seed=E_seed, cv=5)  # fmt: skip
    cur = art.curve("f0", "f3", points=5)
    assert len(cur["alpha"]) == 5 and cur["alpha"][0] == -0.25
    np.testing.assert_allclose(cur["weight"][2], art.predict_pair("f0", "f3", 0.5)[1])
    res = art.invert([0.0, 0.5, -0.5], ["f0", "f1", "f2", "f3"])
    assert res.k != res.l and res.distance >= 0


def _dump(payload) -> bytes:
    buf = io.BytesIO()
    joblib.dump(payload, buf)
    return buf.getvalue()


def test_loading_says_what_is_wrong():
    with pytest.raises(ArtifactError, match="empty artefact"):
        load_artifact(b"")
    with pytest.raises(ArtifactError, match="not a readable style-model artefact"):
        load_artifact(b"definitely not joblib")
    with pytest.raises(ArtifactError, match="format is 'other'"):
        load_artifact(_dump({"format": "other"}))
    with pytest.raises(ArtifactError, match="version 99 is newer"):
        load_artifact(_dump({"format": FORMAT, "format_version": 99}))
    with pytest.raises(ArtifactError, match="version 0 is no longer supported"):
        load_artifact(_dump({"format": FORMAT, "format_version": 0}))
    with pytest.raises(ArtifactError, match="missing field"):
        load_artifact(_dump({"format": FORMAT, "format_version": 1, "kind": "krr"}))


def test_training_and_prediction_errors():
    Z, E, labels, basis, ids, C, E_seed = _training()
    with pytest.raises(TrainingDataError, match="fewer than the 10 cross-validation folds"):
        train_artifact(Z[:6], E[:6], labels[:6], kind="krr", basis=basis, fragment_ids=ids,
                       C=C, E_seed=E_seed)  # fmt: skip
    E_seed = E_seed.copy()
    E_seed[4] = np.nan
    art = train_artifact(Z, E, labels, kind="linear", basis=basis, fragment_ids=ids, C=C,
                         E_seed=E_seed, cv=5)  # fmt: skip
    with pytest.raises(ArtifactError, match="'nope' is not one of the 8 seed fragments"):
        art.predict_pair("f0", "nope", 0.5)
    with pytest.raises(ArtifactError, match="'f4' has no Effort label"):
        art.predict_pair("f0", "f4", 0.5)
