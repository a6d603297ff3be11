"""The evaluation protocol of sec. 8 (Table 1).

Labelled blends are split at random into a training and a test set many times (500 runs
of 85 / 20 in the paper). In every run each method is fitted on the training rows only —
hyperparameters are tuned by K-fold CV *inside* that fit, so test rows never influence
them — and scored by the mean squared error per Effort factor on the test rows. The
report gives the mean and standard deviation of those MSEs over runs.

Runs are independent, so they are spread over ``n_jobs`` processes (joblib); the split
indices are drawn up front from ``seed``, and results are sorted by run, so a report is
identical for a given seed whatever ``n_jobs`` is.
"""

from __future__ import annotations

import json
import logging
import platform
import time
from collections.abc import Sequence

import numpy as np
from joblib import Parallel, delayed

from app.motion.errors import ShapeError
from app.style.headroom import ALPHA_SIGNIFICANCE, headroom_analysis, linear_share
from app.style.model_design import TrainingDataError, single_threaded_blas
from app.style.models import MODEL_LABELS, hyperparameters, make_model
from app.style.vocabulary import FACTORS, MODEL_KINDS

__all__ = [
    "DEFAULT_SPLITS",
    "DEFAULT_TEST_SIZE",
    "random_splits",
    "run_split",
    "evaluate_protocol",
    "compare_on_folds",
    "headroom_report",
    "linear_share_of",
    "report_to_json",
    "report_to_markdown",
]

log = logging.getLogger(__name__)

DEFAULT_SPLITS = 500
DEFAULT_TEST_SIZE = 20


def _check_data(Z, E) -> tuple[np.ndarray, np.ndarray]:
    Z = np.asarray(Z, dtype=np.float64)
    E = np.asarray(E, dtype=np.float64)
    if Z.ndim != 2 or E.shape != (Z.shape[0], 3):
        raise ShapeError(f"Z must be (n, d) and E (n, 3) for the same n, got {Z.shape}, {E.shape}")
    if not (np.all(np.isfinite(Z)) and np.all(np.isfinite(E))):
        raise ShapeError("Z and E must be finite")
    return Z, E


def _n_test(n: int, test_size: float | int) -> int:
    if isinstance(test_size, float) and not float(test_size).is_integer():
        if not 0.0 < test_size < 1.0:
            raise ShapeError(f"a test fraction must lie in (0, 1), got {test_size}")
        k = int(round(test_size * n))
    else:
        k = int(test_size)
    if not 1 <= k <= n - 2:
        raise ShapeError(f"test size {test_size!r} leaves no room for training on {n} examples")
    return k


def random_splits(
    n: int, n_splits: int = DEFAULT_SPLITS, test_size: float | int = DEFAULT_TEST_SIZE, seed=0
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Random (train, test) index pairs, deterministic for ``seed``.

    Parameters
    ----------
    n : int
        Number of labelled examples.
    n_splits : int
        Number of runs.
    test_size : int or float
        Test rows per run (int), or a fraction of ``n`` (float in (0, 1)).
    seed : int

    Returns
    -------
    list of (train (n - t,), test (t,)) sorted int64 arrays

    Examples
    --------
    >>> tr, te = random_splits(105, 1, 20, seed=0)[0]
    >>> len(tr), len(te), len(set(tr) | set(te))
    (85, 20, 105)
    """
    if n_splits < 1:
        raise ShapeError(f"n_splits must be >= 1, got {n_splits}")
    k = _n_test(n, test_size)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n_splits):
        perm = rng.permutation(n)
        out.append((np.sort(perm[k:]), np.sort(perm[:k])))
    return out


@single_threaded_blas
def run_split(Z, E, train, test, methods: Sequence[str], model_params: dict | None = None):
    """Fit every method on ``train`` rows and score it on ``test`` rows.

    Only ``Z[train]`` and ``E[train]`` reach ``fit`` (tuning included); ``Z[test]`` reaches
    ``predict`` only.

    Returns
    -------
    dict
        ``{method: {"mse": (3,) list, "hyperparameters": dict}}``
    """
    params = model_params or {}
    out = {}
    for kind in methods:
        model = make_model(kind, **params.get(kind, {}))
        model.fit(Z[train], E[train])
        err = model.predict(Z[test]) - E[test]
        out[kind] = {"mse": (err**2).mean(0).tolist(), "hyperparameters": hyperparameters(model)}
    return out


def _run_batch(Z, E, batch, methods, model_params):
    """Results of a batch of splits and the CPU seconds the batch took in this process."""
    c0 = time.process_time()
    out = [(r, run_split(Z, E, tr, te, methods, model_params)) for r, tr, te in batch]
    return out, time.process_time() - c0


def evaluate_protocol(
    Z,
    E,
    *,
    methods: Sequence[str] = MODEL_KINDS,
    n_splits: int = DEFAULT_SPLITS,
    test_size: float | int = DEFAULT_TEST_SIZE,
    seed: int = 0,
    n_jobs: int = 1,
    model_params: dict | None = None,
    cv: int = 10,
    noise_floor=None,
    noise_floor_source: str = "unknown",
) -> dict:
    """Run the Table 1 protocol.

    Parameters
    ----------
    Z : (n, 2k + 7) array_like
        z vectors of the labelled blends (:func:`app.style.features.build_z`).
    E : (n, 3) array_like
        Their Effort labels (flow, weight, time).
    methods : sequence of {"linear", "ridge", "krr", "svr"}
    n_splits : int
        Number of random splits (500 in the paper).
    test_size : int or float
        Test rows per split, or a fraction.
    seed : int
        Seed of the splits (and of the CV fold shuffles, through ``random_state``).
    n_jobs : int
        Worker processes (joblib; -1 = all cores).
    model_params : dict, optional
        Per-method constructor overrides, e.g. ``{"krr": {"endpoints": True}}``.
    cv : int
        Folds of the tuning inside each training split.
    noise_floor : (3,) array_like, optional
        The labels' test-MSE floor (:func:`app.style.headroom.noise_floor`); None = unknown.
    noise_floor_source : str
        Where the floor comes from, reported with it.

    Returns
    -------
    dict
        ``{"settings": {...}, "methods": {kind: {factor: {"mse_mean", "mse_std"}, "mean":
        {...}, "hyperparameters": {name: [[value, count], ...]}}}, "per_split": {kind:
        (n_splits, 3) list}, "headroom": :func:`headroom_report` (with the linear baseline
        among the methods), "elapsed_s": wall seconds, "cpu_s": CPU seconds of the fits
        summed over workers (a load-independent cost)}``
    """
    Z, E = _check_data(Z, E)
    unknown = [m for m in methods if m not in MODEL_KINDS]
    if unknown:
        raise ValueError(f"unknown methods {unknown}; expected a subset of {MODEL_KINDS}")
    splits = random_splits(len(Z), n_splits, test_size, seed)
    n_train = len(splits[0][0])
    if n_train < cv:
        raise TrainingDataError(
            f"each training split has {n_train} examples, fewer than the {cv} CV folds"
        )
    params = _method_params(methods, model_params, cv, seed)
    t0 = time.perf_counter()
    results, cpu = _run_splits(Z, E, splits, methods, params, n_jobs)
    elapsed = time.perf_counter() - t0
    report: dict = {
        "settings": {
            "n_examples": int(len(Z)),
            "n_features": int(Z.shape[1]),
            "n_splits": int(n_splits),
            "test_size": test_size,
            "n_test": int(len(splits[0][1])),
            "seed": int(seed),
            "cv": int(cv),
            "methods": list(methods),
            "model_params": {k: make_model(k, **p).get_params() for k, p in params.items()},
            "n_jobs": n_jobs,
        },
        "methods": {},
        "per_split": {},
        "elapsed_s": elapsed,
        "cpu_s": cpu,
        "python": platform.python_version(),
    }
    for kind in methods:
        M = np.array([res[kind]["mse"] for _, res in results])  # (n_splits, 3)
        report["methods"][kind] = _method_entry(kind, M, results)
        report["per_split"][kind] = M.tolist()
    if "linear" in methods:
        report["headroom"] = headroom_report(
            report["per_split"], linear_share_of(Z, E), noise_floor, noise_floor_source
        )
    log.info("evaluated %d splits x %d methods in %.1f s", n_splits, len(methods), elapsed)
    return report


def _method_params(methods, model_params: dict | None, cv: int, seed: int) -> dict:
    """Constructor arguments per method: the overrides, with the protocol's folds and seed."""
    params = {}
    for kind in methods:
        p = dict((model_params or {}).get(kind, {}))
        if kind != "linear":
            p.setdefault("cv", cv)
            p.setdefault("random_state", seed)
        params[kind] = p
    return params


def _run_splits(Z, E, splits, methods, params: dict, n_jobs: int) -> tuple[list, float]:
    """Every split's results in split order, and the CPU seconds of the fits.

    With more than one worker the splits are dealt round-robin into batches (about four
    per worker), one joblib task each.
    """
    jobs = [(r, tr, te) for r, (tr, te) in enumerate(splits)]
    n_workers = 1 if n_jobs in (0, 1) else n_jobs
    if n_workers == 1:
        results, cpu = _run_batch(Z, E, jobs, methods, params)
    else:
        n_batches = max(1, min(len(jobs), 4 * (n_workers if n_workers > 0 else 2)))
        batches = [jobs[b::n_batches] for b in range(n_batches)]
        parts = Parallel(n_jobs=n_workers)(
            delayed(_run_batch)(Z, E, b, methods, params) for b in batches
        )
        results = [r for part, _ in parts for r in part]
        cpu = sum(c for _, c in parts)
    results.sort(key=lambda t: t[0])
    return results, cpu


def _method_entry(kind: str, M: np.ndarray, results: list) -> dict:
    """One method's row of the report: test MSE mean and spread per factor and overall
    (``M`` is (n_splits, 3)), its Table 1 label and the tally of chosen hyperparameters."""
    entry = {
        f: {"mse_mean": float(M[:, i].mean()), "mse_std": float(M[:, i].std())}
        for i, f in enumerate(FACTORS)
    }
    entry["mean"] = {"mse_mean": float(M.mean()), "mse_std": float(M.mean(1).std())}
    entry["label"] = MODEL_LABELS[kind]
    entry["hyperparameters"] = _tally([res[kind]["hyperparameters"] for _, res in results])
    return entry


def linear_share_of(Z, E) -> np.ndarray:
    """R^2 (3,) of linear interpolation (the baseline) on labelled blends ``Z``, ``E``."""
    Z, E = _check_data(Z, E)
    return linear_share(E, make_model("linear").fit(Z, E).predict(Z))


def headroom_report(per_split: dict, share, floor=None, source: str = "unknown") -> dict:
    """``{"noise_floor_source", "alpha", "factors": headroom_analysis(...)}`` of a report."""
    return {
        "noise_floor_source": source if floor is not None else "unknown",
        "alpha": ALPHA_SIGNIFICANCE,
        "factors": headroom_analysis(per_split, floor, share),
    }


@single_threaded_blas
def compare_on_folds(Z, E, estimators: dict, *, cv: int = 10, seed: int = 0) -> dict:
    """Cross-validated MSE of several model recipes on the same rows and the same folds.

    Every estimator (unfitted, or fitted: it is cloned, so only its constructor parameters
    count -- a tuned model re-tunes inside every training fold) is fitted on the training
    part of each of ``cv`` shuffled folds (``KFold(cv, shuffle=True, random_state=seed)``)
    and scored on the held-out part, so the per-fold errors of two recipes are paired.

    Parameters
    ----------
    Z : (n, d) ; E : (n, 3)
    estimators : dict
        ``{name: estimator}``.
    cv, seed : int

    Returns
    -------
    dict
        ``{"cv": cv, "seed": seed, "n_rows": n, "scores": {name: {"flow", "weight", "time",
        "mean", "per_fold": (cv, 3) list}}}``.
    """
    from sklearn.base import clone
    from sklearn.model_selection import KFold

    Z, E = _check_data(Z, E)
    if not 2 <= cv <= len(Z):
        raise ShapeError(f"cv must lie in 2..{len(Z)} for {len(Z)} rows, got {cv}")
    folds = list(KFold(cv, shuffle=True, random_state=seed).split(Z))
    scores = {}
    for name, est in estimators.items():
        M = np.zeros((cv, 3))
        for k, (tr, va) in enumerate(folds):
            model = clone(est)
            if "cv" in model.get_params():  # inner tuning folds cannot outnumber the rows
                model.set_params(cv=max(2, min(int(model.get_params()["cv"]), len(tr))))
            model.fit(Z[tr], E[tr])
            M[k] = ((model.predict(Z[va]) - E[va]) ** 2).mean(0)
        m = M.mean(0)
        scores[name] = {
            **{f: float(m[i]) for i, f in enumerate(FACTORS)},
            "mean": float(m.mean()),
            "per_fold": M.tolist(),
        }
    return {"cv": int(cv), "seed": int(seed), "n_rows": int(len(Z)), "scores": scores}


def _tally(hps: list[dict]) -> dict:
    """How often each chosen hyperparameter value occurred, per name and factor."""
    out: dict = {}
    names = {k for h in hps for k, v in h.items() if isinstance(v, list)}  # per-factor values
    for name in sorted(names):
        per_factor = []
        for f in range(len(FACTORS)):
            vals, counts = np.unique([h[name][f] for h in hps if name in h], return_counts=True)
            per_factor.append([[float(v), int(c)] for v, c in zip(vals, counts, strict=True)])
        out[name] = dict(zip(FACTORS, per_factor, strict=True))
    return out


def report_to_json(report: dict, *, per_split: bool = False) -> str:
    """The report as indented JSON (without the per-split MSEs unless asked)."""
    data = dict(report)
    if not per_split:
        data.pop("per_split", None)
    return json.dumps(data, indent=2, sort_keys=False)


def report_to_markdown(report: dict, *, methods: Sequence[str] | None = None) -> str:
    """Table 1 layout: one column per method, one row per factor, ``mean ± std``."""
    kinds = list(methods or report["methods"].keys())
    head = "| Function approximation method | " + " | ".join(
        report["methods"][k]["label"] for k in kinds
    )
    lines = [head + " |", "|---|" + "---:|" * len(kinds)]
    for f in (*FACTORS, "mean"):
        title = f"{f.capitalize()} MSE" if f != "mean" else "Mean MSE"
        cells = [
            f"{report['methods'][k][f]['mse_mean']:.3f} ± {report['methods'][k][f]['mse_std']:.3f}"
            for k in kinds
        ]
        lines.append(f"| {title} | " + " | ".join(cells) + " |")
    s = report["settings"]
    lines.append("")
    lines.append(
        f"{s['n_splits']} random splits of {s['n_examples']} labelled blends "
        f"({s['n_examples'] - s['n_test']} train / {s['n_test']} test), "
        f"{s['cv']}-fold tuning inside each training split, seed {s['seed']}."
    )
    if "headroom" in report:
        lines += ["", *headroom_markdown(report["headroom"], report["methods"])]
    return "\n".join(lines) + "\n"


def _p_text(p) -> str:
    return "p n/a" if p is None else ("p < 0.001" if p < 0.001 else f"p = {p:.3f}")


def headroom_markdown(headroom: dict, methods: dict) -> list[str]:
    """The headroom table: floor, linear share, and each model's share with its p-value."""
    factors = headroom["factors"]
    kinds = list(next(iter(factors.values()))["methods"])
    labels = [methods[k]["label"] if k in methods else k for k in kinds]
    lines = [
        "| Factor | Noise floor | Linear R² | " + " | ".join(
            f"{lab}: share of headroom" for lab in labels) + " |",
        "|---|---:|---:|" + "---:|" * len(kinds),
    ]
    for f, row in factors.items():
        floor = row["noise_floor"]
        cells = []
        for k in kinds:
            m = row["methods"][k]
            share = m["headroom_share"]
            text = (f"{share:.0%}" if share is not None else f"gain {m['gain']:+.3f}")
            text += f" ({_p_text(m['p_value'])})"
            if not m["significant"]:
                text += f" {m['verdict']}"
            cells.append(text)
        floor_text = floor if isinstance(floor, str) else f"{floor:.3f}"
        r2 = row["linear_share"]
        r2_text = "n/a" if r2 is None else f"{r2:.3f}"
        lines.append(f"| {f.capitalize()} | {floor_text} | {r2_text} | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append(
        "Share of headroom = (MSE_linear - MSE) / (MSE_linear - noise floor); noise floor "
        f"from {headroom['noise_floor_source']}. p: Wilcoxon signed-rank test of the per-split "
        f"MSE differences from linear (two-sided); significant means p < {headroom['alpha']} "
        "with a gain. The splits overlap, so p is optimistic."
    )
    return lines
