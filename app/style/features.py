"""Feature vectors of sec. 6: time normalisation, a PCA content basis and the z vector.

Each fragment's content features (for instance :func:`app.motion.pose.content_features` of
its pose array, (F, D) joint exponential maps) are stretched or shrunk to a set length
``n_frames``, flattened, and projected on a PCA basis fitted on the *seed* fragments
only. With ``c_i`` the PCA coefficients of fragment i and ``e_i`` its Effort
``(flow, weight, time)``, the input of the style regressors is

    z^alpha_{i,j} = [c_i, c_j, e_i, e_j, alpha]        (width 2k + 7)

The tail of width 7 is fixed whatever k is, so models can read e_i, e_j and alpha from
columns ``[-7:-4]``, ``[-4:-1]`` and ``-1``. Fitting the basis uses no Effort labels, so a
basis fitted on all seed fragments leaks nothing into an evaluation split.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from app.motion.errors import ShapeError

__all__ = [
    "DEFAULT_N_FRAMES",
    "DEFAULT_N_COMPONENTS",
    "ContentBasis",
    "time_normalise",
    "stack_fragments",
    "fit_content_basis",
    "build_z",
    "z_layout",
]

#: Frames every fragment is resampled to before PCA.
DEFAULT_N_FRAMES = 32
#: The paper found two or three components enough.
DEFAULT_N_COMPONENTS = 3


def _as_sequence(X, what: str) -> np.ndarray:
    arr = np.asarray(X, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise ShapeError(f"{what} must have shape (F, D) with F >= 1, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ShapeError(f"{what} contains NaN or infinite values")
    return arr


def time_normalise(X, n_frames: int = DEFAULT_N_FRAMES) -> np.ndarray:
    """Stretch or shrink a sequence to ``n_frames`` by linear interpolation in time.

    Parameters
    ----------
    X : (F, D) array_like
        One row per frame (e.g. joint exponential maps, radians).
    n_frames : int
        Output length (>= 2).

    Returns
    -------
    (n_frames, D) float64
        Row 0 is ``X[0]`` and the last row is ``X[-1]``.

    Examples
    --------
    >>> time_normalise([[0.0], [2.0]], 3).ravel().tolist()
    [0.0, 1.0, 2.0]
    """
    if not isinstance(n_frames, int | np.integer) or n_frames < 2:
        raise ShapeError(f"n_frames must be an integer >= 2, got {n_frames!r}")
    arr = _as_sequence(X, "sequence")
    F = arr.shape[0]
    if F == 1:
        return np.repeat(arr, n_frames, axis=0)
    t = np.linspace(0.0, F - 1.0, n_frames)
    lo = np.minimum(np.floor(t).astype(np.int64), F - 2)
    w = (t - lo)[:, None]
    return (1.0 - w) * arr[lo] + w * arr[lo + 1]


def stack_fragments(seqs: Sequence, n_frames: int = DEFAULT_N_FRAMES) -> np.ndarray:
    """Time-normalise and flatten fragments: list of (F_i, D) -> (N, n_frames * D)."""
    if len(seqs) == 0:
        raise ShapeError("need at least one fragment")
    rows = [time_normalise(s, n_frames).reshape(-1) for s in seqs]
    widths = {r.size for r in rows}
    if len(widths) != 1:
        raise ShapeError(
            f"fragments have different feature widths {sorted(w // n_frames for w in widths)}; "
            "they must share a skeleton"
        )
    return np.vstack(rows)


@dataclass(frozen=True)
class ContentBasis:
    """A PCA basis of time-normalised fragments.

    Attributes
    ----------
    n_frames : int
        Length fragments are resampled to.
    n_features : int
        Width D of one frame of content features.
    mean : (n_frames * D,) float64
        Mean of the flattened seed fragments.
    components : (k, n_frames * D) float64
        Orthonormal principal directions, by decreasing variance.
    explained_variance : (k,) float64
        Variance of the seed coefficients along each direction.
    """

    n_frames: int
    n_features: int
    mean: np.ndarray
    components: np.ndarray
    explained_variance: np.ndarray

    @property
    def n_components(self) -> int:
        return int(self.components.shape[0])

    def transform(self, seqs: Sequence) -> np.ndarray:
        """PCA coefficients of fragments: list of (F_i, D) -> (N, k)."""
        S = stack_fragments(seqs, self.n_frames)
        if S.shape[1] != self.mean.size:
            raise ShapeError(
                f"fragments have {S.shape[1] // self.n_frames} features per frame, "
                f"the basis was fitted on {self.n_features}"
            )
        return (S - self.mean) @ self.components.T

    def truncate(self, n_components: int) -> ContentBasis:
        """The same basis keeping only the first ``n_components`` directions."""
        if not 1 <= n_components <= self.n_components:
            raise ShapeError(f"n_components must be in 1..{self.n_components}, got {n_components}")
        return ContentBasis(
            self.n_frames,
            self.n_features,
            self.mean,
            self.components[:n_components],
            self.explained_variance[:n_components],
        )

    def to_dict(self) -> dict:
        """Plain arrays and ints, for artefacts."""
        return {
            "n_frames": self.n_frames,
            "n_features": self.n_features,
            "mean": self.mean,
            "components": self.components,
            "explained_variance": self.explained_variance,
        }

    @classmethod
    def from_dict(cls, d: dict) -> ContentBasis:
        return cls(
            int(d["n_frames"]),
            int(d["n_features"]),
            np.asarray(d["mean"], dtype=np.float64),
            np.asarray(d["components"], dtype=np.float64),
            np.asarray(d["explained_variance"], dtype=np.float64),
        )


def fit_content_basis(
    seqs: Sequence, n_components: int = DEFAULT_N_COMPONENTS, n_frames: int = DEFAULT_N_FRAMES
) -> ContentBasis:
    """Fit a PCA basis on seed fragments.

    Parameters
    ----------
    seqs : sequence of (F_i, D) arrays
        Content features of the seed fragments (same D).
    n_components : int
        Directions kept, ``1 <= k <= min(N, n_frames * D)``; when fewer directions have
        non-zero variance the extra ones are still orthonormal but carry zero variance.
    n_frames : int
        Length of the time normalisation.

    Returns
    -------
    ContentBasis
    """
    S = stack_fragments(seqs, n_frames)
    N, L = S.shape
    if not isinstance(n_components, int | np.integer) or not 1 <= n_components <= min(N, L):
        raise ShapeError(
            f"n_components must be an integer in 1..{min(N, L)} for {N} fragments, "
            f"got {n_components!r}"
        )
    mean = S.mean(0)
    _, s, Vt = np.linalg.svd(S - mean, full_matrices=False)
    # a deterministic sign: the largest-magnitude loading of each direction is positive
    signs = np.sign(Vt[np.arange(Vt.shape[0]), np.abs(Vt).argmax(1)])
    signs[signs == 0] = 1.0
    Vt = Vt * signs[:, None]
    var = s**2 / max(N - 1, 1)
    k = int(n_components)
    return ContentBasis(int(n_frames), L // n_frames, mean, Vt[:k].copy(), var[:k].copy())


def z_layout(n_components: int) -> dict[str, slice]:
    """Column slices of z: ``c_i``, ``c_j``, ``e_i``, ``e_j``, ``alpha``."""
    k = int(n_components)
    return {
        "c_i": slice(0, k),
        "c_j": slice(k, 2 * k),
        "e_i": slice(2 * k, 2 * k + 3),
        "e_j": slice(2 * k + 3, 2 * k + 6),
        "alpha": slice(2 * k + 6, 2 * k + 7),
    }


def build_z(C, E, pairs, alpha) -> np.ndarray:
    """Assemble z vectors for blends of seed fragments.

    Parameters
    ----------
    C : (N, k) array_like
        PCA coefficients of the N seed fragments.
    E : (N, 3) array_like
        Their Effort (flow, weight, time), in [-3, 3].
    pairs : (n, 2) array_like of int
        Indices (i, j) into C/E of each blend's two source fragments.
    alpha : (n,) array_like or float
        Interpolation parameter of each blend (broadcast when scalar).

    Returns
    -------
    (n, 2k + 7) float64
    """
    C = np.asarray(C, dtype=np.float64)
    E = np.asarray(E, dtype=np.float64)
    P = np.asarray(pairs)
    if C.ndim != 2 or E.shape != (C.shape[0], 3):
        raise ShapeError(
            f"C must be (N, k) and E (N, 3) for the same N, got {C.shape} and {E.shape}"
        )
    if P.ndim != 2 or P.shape[1] != 2 or not np.issubdtype(P.dtype, np.integer):
        raise ShapeError(f"pairs must be an (n, 2) integer array, got {P.shape} {P.dtype}")
    if P.size and (P.min() < 0 or P.max() >= C.shape[0]):
        raise ShapeError(f"pair indices must lie in 0..{C.shape[0] - 1}")
    a = np.broadcast_to(np.asarray(alpha, dtype=np.float64), (P.shape[0],))
    if not np.all(np.isfinite(a)) or not np.all(np.isfinite(C)) or not np.all(np.isfinite(E)):
        raise ShapeError("C, E and alpha must be finite")
    i, j = P[:, 0], P[:, 1]
    return np.hstack([C[i], C[j], E[i], E[j], a[:, None]])
