"""Trained style models as versioned artefacts.

An artefact holds everything needed to use a model in a later process: the fitted
estimator, its kind and chosen hyperparameters, the ids of the labels it was trained on,
its cross-validation scores, the PCA content basis and the seed fragments' coefficients
and Effort (so a prediction needs only fragment ids and alpha), the training settings,
and the library versions it was built with.

:func:`save_artifact` / :func:`load_artifact` convert to and from bytes (joblib, i.e.
pickle: **load only artefacts you trust**, e.g. those this system wrote). Loading checks
the format name and version and says what is wrong; a version mismatch of scikit-learn
or numpy is logged, not fatal. Files: :mod:`app.folders.artifacts`.
"""

from __future__ import annotations

import datetime as _dt
import io
import logging
import platform
from dataclasses import dataclass, field

import joblib
import numpy as np

from app.motion.errors import MotionError, ShapeError
from app.style.features import ContentBasis
from app.style.vocabulary import ALPHA_RANGE, FACTORS

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "ArtifactError",
    "StyleModelArtifact",
    "library_versions",
    "train_artifact",
    "train_from_dataset",
    "select_n_components",
    "save_artifact",
    "load_artifact",
]

log = logging.getLogger(__name__)

FORMAT = "motionstyle.style-model"
FORMAT_VERSION = 1


class ArtifactError(MotionError):
    """Bytes that are not a usable style-model artefact (wrong format, version, content)."""


def library_versions() -> dict:
    """Versions of the libraries a model depends on."""
    import scipy
    import sklearn

    from app import __version__

    return {
        "motionstyle": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "scikit-learn": sklearn.__version__,
        "joblib": joblib.__version__,
    }


@dataclass
class StyleModelArtifact:
    """A fitted style model with its provenance.

    Attributes
    ----------
    kind : str
        ``"linear"``, ``"ridge"``, ``"krr"`` or ``"svr"``.
    model : estimator
        Fitted; ``predict(Z (n, 2k + 7)) -> (n, 3)``.
    hyperparameters : dict
        Chosen values, one per factor (see :func:`app.style.models.hyperparameters`).
    label_ids : list[str]
        Ids of the labelled blends it was trained on, in row order.
    cv_scores : dict
        Cross-validated MSE ``{"flow", "weight", "time", "mean"}``.
    basis : ContentBasis
    fragment_ids : list[str]
    fragment_coefficients : (N, k) float64
    fragment_efforts : (N, 3) float64, NaN for unlabelled fragments
    settings : dict
        Training settings (cv, seed, n_components, n_frames, ...).
    versions : dict
        :func:`library_versions` at training time.
    created_at : str
        ISO 8601 UTC.
    """

    kind: str
    model: object
    hyperparameters: dict
    label_ids: list
    cv_scores: dict
    basis: ContentBasis
    fragment_ids: list
    fragment_coefficients: np.ndarray
    fragment_efforts: np.ndarray
    settings: dict = field(default_factory=dict)
    versions: dict = field(default_factory=library_versions)
    created_at: str = field(
        default_factory=lambda: _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    )
    format_version: int = FORMAT_VERSION

    # -- prediction ------------------------------------------------------------------

    def fragment_index(self, fragment_id: str) -> int:
        try:
            return self.fragment_ids.index(fragment_id)
        except ValueError:
            raise ArtifactError(
                f"fragment {fragment_id!r} is not one of the {len(self.fragment_ids)} seed "
                "fragments this model knows"
            ) from None

    def _labelled(self, k: int) -> np.ndarray:
        e = self.fragment_efforts[k]
        if not np.all(np.isfinite(e)):
            raise ArtifactError(
                f"fragment {self.fragment_ids[k]!r} has no Effort label; the model needs it"
            )
        return e

    def predict_z(self, Z) -> np.ndarray:
        """Predicted Effort (n, 3) of z vectors (n, 2k + 7)."""
        return np.asarray(self.model.predict(np.atleast_2d(Z)), dtype=np.float64)

    def predict_pair(self, fragment_i: str, fragment_j: str, alpha) -> np.ndarray:
        """Predicted Effort of the blend X^alpha of two seed fragments.

        Returns (3,) for a scalar alpha, (n, 3) for an array of alphas.
        """
        i, j = self.fragment_index(fragment_i), self.fragment_index(fragment_j)
        a = np.atleast_1d(np.asarray(alpha, dtype=np.float64))
        if not np.all(np.isfinite(a)):
            raise ShapeError("alpha must be finite")
        C, ei, ej = self.fragment_coefficients, self._labelled(i), self._labelled(j)
        n = len(a)
        Z = np.hstack([np.tile(C[i], (n, 1)), np.tile(C[j], (n, 1)),
                       np.tile(ei, (n, 1)), np.tile(ej, (n, 1)), a[:, None]])  # fmt: skip
        out = self.predict_z(Z)
        return out[0] if np.ndim(alpha) == 0 else out

    def curve(self, fragment_i: str, fragment_j: str, points: int = 31, alpha_range=ALPHA_RANGE):
        """Figure 1 curve: ``{"alpha": [...], "flow": [...], "weight": [...], "time": [...]}``."""
        a = np.linspace(alpha_range[0], alpha_range[1], points)
        E = self.predict_pair(fragment_i, fragment_j, a)
        return {"alpha": a.tolist(), **{f: E[:, k].tolist() for k, f in enumerate(FACTORS)}}

    def invert(self, target, candidate_ids, **kwargs):
        """Eq. 12 over the candidate fragments (ids); see :func:`app.style.inversion.invert_style`.

        The returned ``k`` and ``l`` index ``candidate_ids``.
        """
        from app.style.inversion import invert_style

        idx = [self.fragment_index(f) for f in candidate_ids]
        E = np.array([self._labelled(k) for k in idx])
        return invert_style(self.model, target, self.fragment_coefficients[idx], E, **kwargs)

    def metadata(self) -> dict:
        """JSON-ready description (no arrays, no estimator)."""
        return {
            "format": FORMAT,
            "format_version": self.format_version,
            "kind": self.kind,
            "hyperparameters": self.hyperparameters,
            "n_labels": len(self.label_ids),
            "label_ids": list(self.label_ids),
            "cv_scores": self.cv_scores,
            "n_components": self.basis.n_components,
            "fragment_ids": list(self.fragment_ids),
            "settings": self.settings,
            "versions": self.versions,
            "created_at": self.created_at,
        }


# -- training ----------------------------------------------------------------------


def _cv_scores(model, kind: str, Z, E, cv: int, seed: int) -> dict:
    """CV MSE at the chosen hyperparameters (the tuned models record it during fit)."""
    if hasattr(model, "cv_mse_"):
        m = np.asarray(model.cv_mse_, dtype=np.float64)
    else:  # the baseline has nothing to fit: its CV error is its error on every fold
        from sklearn.model_selection import KFold

        from app.style.models import make_model

        err = np.zeros(3)
        folds = KFold(cv, shuffle=True, random_state=seed).split(Z)
        for tr, va in folds:
            p = make_model(kind).fit(Z[tr], E[tr]).predict(Z[va])
            err += ((p - E[va]) ** 2).mean(0)
        m = err / cv
    return {**{f: float(m[k]) for k, f in enumerate(FACTORS)}, "mean": float(m.mean())}


def train_artifact(
    Z,
    E,
    label_ids,
    *,
    kind: str,
    basis: ContentBasis,
    fragment_ids,
    C,
    E_seed,
    cv: int = 10,
    seed: int = 0,
    settings: dict | None = None,
    **model_params,
) -> StyleModelArtifact:
    """Fit a model of ``kind`` on z vectors and wrap it as an artefact.

    Parameters
    ----------
    Z : (n, 2k + 7) ; E : (n, 3)
        Training rows and their Effort.
    label_ids : sequence of str, length n
    kind : {"linear", "ridge", "krr", "svr"}
    basis : ContentBasis
        The basis Z's content coefficients come from.
    fragment_ids : sequence of str, length N ; C : (N, k) ; E_seed : (N, 3)
        Seed fragments (NaN Effort where unlabelled).
    cv, seed : int
        Tuning folds and fold seed.
    **model_params
        Constructor overrides (``endpoints``, ``prior``, grids).

    Raises
    ------
    TrainingDataError
        Fewer labelled rows than folds.
    """
    from app.style.model_design import TrainingDataError
    from app.style.models import hyperparameters, make_model

    Z = np.asarray(Z, dtype=np.float64)
    E = np.asarray(E, dtype=np.float64)
    if len(label_ids) != len(Z):
        raise ShapeError(f"{len(label_ids)} label ids for {len(Z)} rows")
    if len(Z) < cv:
        raise TrainingDataError(
            f"{len(Z)} labelled blends are fewer than the {cv} cross-validation folds; "
            f"label at least {cv} blends"
        )
    params = {} if kind == "linear" else {"cv": cv, "random_state": seed, **model_params}
    model = make_model(kind, **params).fit(Z, E)
    C = np.asarray(C, dtype=np.float64)
    if C.shape[1] != basis.n_components or Z.shape[1] != 2 * basis.n_components + 7:
        raise ShapeError(
            f"z width {Z.shape[1]} and coefficients {C.shape} do not match a basis of "
            f"{basis.n_components} components"
        )
    return StyleModelArtifact(
        kind=kind,
        model=model,
        hyperparameters=hyperparameters(model),
        label_ids=[str(i) for i in label_ids],
        cv_scores=_cv_scores(model, kind, Z, E, cv, seed),
        basis=basis,
        fragment_ids=[str(f) for f in fragment_ids],
        fragment_coefficients=C,
        fragment_efforts=np.asarray(E_seed, dtype=np.float64),
        settings={"cv": cv, "seed": seed, "n_components": basis.n_components,
                  "n_frames": basis.n_frames, **(settings or {}),
                  **{k: v for k, v in params.items() if k not in ("cv", "random_state")}},
    )  # fmt: skip


def select_n_components(ds, candidates=(1, 2, 3, 4, 5), *, cv: int = 10, seed: int = 0):
    """Choose the number of PCA components by the kernel ridge CV error (training rows only).

    Returns
    -------
    best : int
    scores : dict[int, float]
        Mean CV MSE per candidate.
    """
    from app.style.dataset import training_arrays
    from app.style.models import make_model

    scores = {}
    for k in candidates:
        if k > len(ds.fragments):
            continue
        ta = training_arrays(ds, n_components=k)
        m = make_model("krr", cv=cv, random_state=seed).fit(ta.Z, ta.E)
        scores[int(k)] = float(np.mean(m.cv_mse_))
    if not scores:
        raise ShapeError("no candidate number of components fits the dataset")
    best = min(scores, key=scores.get)
    log.info("PCA components by CV: %s -> %d", scores, best)
    return best, scores


def train_from_dataset(
    ds,
    kind: str = "krr",
    *,
    n_components: int | None = 3,
    cv: int = 10,
    seed: int = 0,
    calibrate_experts: bool = False,
    **model_params,
) -> StyleModelArtifact:
    """Train an artefact on a :class:`app.style.dataset.Dataset`.

    ``n_components=None`` picks it by :func:`select_n_components`.
    """
    from app.style.dataset import training_arrays

    settings = {}
    if n_components is None:
        n_components, scores = select_n_components(ds, cv=cv, seed=seed)
        settings["n_components_cv"] = scores
    ta = training_arrays(ds, n_components=n_components, calibrate_experts=calibrate_experts)
    settings["calibrate_experts"] = calibrate_experts
    return train_artifact(
        ta.Z, ta.E, ta.label_ids, kind=kind, basis=ta.basis, fragment_ids=ta.fragment_ids,
        C=ta.C, E_seed=ta.E_seed, cv=cv, seed=seed, settings=settings, **model_params,
    )  # fmt: skip


# -- bytes ----------------------------------------------------------------------------


def save_artifact(obj: StyleModelArtifact) -> bytes:
    """Serialise an artefact (joblib, compressed)."""
    if not isinstance(obj, StyleModelArtifact):
        raise ArtifactError(f"expected a StyleModelArtifact, got {type(obj).__name__}")
    payload = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "kind": obj.kind,
        "model": obj.model,
        "hyperparameters": obj.hyperparameters,
        "label_ids": list(obj.label_ids),
        "cv_scores": obj.cv_scores,
        "basis": obj.basis.to_dict(),
        "fragment_ids": list(obj.fragment_ids),
        "fragment_coefficients": np.asarray(obj.fragment_coefficients),
        "fragment_efforts": np.asarray(obj.fragment_efforts),
        "settings": obj.settings,
        "versions": obj.versions,
        "created_at": obj.created_at,
    }
    buf = io.BytesIO()
    joblib.dump(payload, buf, compress=3)
    return buf.getvalue()


_REQUIRED = ("kind", "model", "hyperparameters", "label_ids", "cv_scores", "basis",
             "fragment_ids", "fragment_coefficients", "fragment_efforts")  # fmt: skip


def load_artifact(data: bytes) -> StyleModelArtifact:
    """Deserialise an artefact written by :func:`save_artifact`.

    Raises
    ------
    ArtifactError
        Not a joblib file, not a style-model artefact, a format version this code does
        not read, or missing fields.
    """
    if not isinstance(data, bytes | bytearray | memoryview) or len(data) == 0:
        raise ArtifactError("empty artefact: expected the bytes of a saved style model")
    try:
        payload = joblib.load(io.BytesIO(bytes(data)))
    except Exception as exc:  # noqa: BLE001 - any unpickling failure means "not readable"
        raise ArtifactError(
            f"not a readable style-model artefact ({type(exc).__name__}: {exc})"
        ) from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        got = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
        raise ArtifactError(f"not a style-model artefact: format is {got!r}, expected {FORMAT!r}")
    version = payload.get("format_version")
    if not isinstance(version, int):
        raise ArtifactError(f"artefact has no integer format_version (got {version!r})")
    if version > FORMAT_VERSION:
        raise ArtifactError(
            f"artefact format version {version} is newer than this motionstyle reads "
            f"({FORMAT_VERSION}); upgrade motionstyle"
        )
    if version < FORMAT_VERSION:
        raise ArtifactError(
            f"artefact format version {version} is no longer supported (current "
            f"{FORMAT_VERSION}); retrain the model"
        )
    missing = [k for k in _REQUIRED if k not in payload]
    if missing:
        raise ArtifactError(f"artefact is missing field(s): {', '.join(missing)}")
    now = library_versions()
    for lib in ("scikit-learn", "numpy"):
        then = payload.get("versions", {}).get(lib)
        if then and then != now[lib]:
            log.warning("artefact was built with %s %s, running %s", lib, then, now[lib])
    return StyleModelArtifact(
        kind=payload["kind"],
        model=payload["model"],
        hyperparameters=payload["hyperparameters"],
        label_ids=list(payload["label_ids"]),
        cv_scores=payload["cv_scores"],
        basis=ContentBasis.from_dict(payload["basis"]),
        fragment_ids=list(payload["fragment_ids"]),
        fragment_coefficients=np.asarray(payload["fragment_coefficients"], dtype=np.float64),
        fragment_efforts=np.asarray(payload["fragment_efforts"], dtype=np.float64),
        settings=payload.get("settings", {}),
        versions=payload.get("versions", {}),
        created_at=payload.get("created_at", ""),
        format_version=version,
    )
