"""Exact K nearest content neighbours without all pairs (``dtw_neighbours.ssd_neighbours``).

Fragments are generated from the Bandai takes: content features of a few dozen takes
(``pose.content_features`` of ``pose.encode``), cut into windows of 60-180 frames,
time-warped by a random monotone warp (0.8-1.25x length) and perturbed by Gaussian noise.

Tables:

1. exactness on a subset: neighbours of every fragment against the exhaustive
   ``ssd_matrix`` (ties by index), with both timed in the same run;
2. K-NN time at growing N, with the DPs on the reduced frames, the exact DPs started and
   finished per row, and the extrapolation to the target N (x N^2).

The 20,000-fragment case, with its pruning statistics and a time guard, is
``bench.bench_knn_large``.

Run: ``.venv/bin/python -m bench.bench_knn [--sizes 1000 2000 ...] [--check 1000]``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from bench.common import fmt_time, print_table

REPO_ROOT = Path(__file__).resolve().parent.parent
BANDAI = REPO_ROOT.parent / "shared" / "data" / "bandai-namco-1" / "data"


def bandai_features(n_takes: int, rng: np.random.Generator) -> list[np.ndarray]:
    from app.motion import bvh, pose

    files = sorted(BANDAI.glob("*.bvh"))
    picks = rng.choice(len(files), size=min(n_takes, len(files)), replace=False)
    return [pose.content_features(pose.encode(bvh.parse(files[k].read_text()))) for k in picks]


def warp_and_perturb(W: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """``W`` (T, D) time-warped by a random monotone warp to 0.8-1.25x its length, plus
    Gaussian noise of 0.02."""
    T = W.shape[0]
    L = int(T * rng.uniform(0.8, 1.25))
    u = np.linspace(0.0, 1.0, L)
    w = (u + 0.15 * rng.uniform(-1, 1) * np.sin(np.pi * u)) * (T - 1)  # monotone warp
    Y = np.stack([np.interp(w, np.arange(T), W[:, d]) for d in range(W.shape[1])], axis=1)
    return np.ascontiguousarray(Y + rng.normal(scale=0.02, size=Y.shape))


def make_fragments(takes, n: int, rng: np.random.Generator) -> list[np.ndarray]:
    out = []
    while len(out) < n:
        F = takes[int(rng.integers(len(takes)))]
        T = int(rng.integers(60, 181))
        if F.shape[0] <= T:
            continue
        a = int(rng.integers(F.shape[0] - T))
        out.append(warp_and_perturb(F[a : a + T], rng))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench.bench_knn", description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 2000, 4000])
    parser.add_argument("--check", type=int, default=1000, help="subset checked exhaustively")
    parser.add_argument("-k", type=int, default=10)
    parser.add_argument("--target", type=int, default=20000)
    args = parser.parse_args(argv)
    from app.motion import dtw, dtw_neighbours

    rng = np.random.default_rng(2006)
    takes = bandai_features(40, rng)
    frags = make_fragments(takes, max(max(args.sizes), args.check), rng)
    dtw_neighbours.ssd_neighbours(frags[:50], 3)  # compile
    dtw.ssd_matrix(frags[:10])

    sub = frags[: args.check]
    t0 = time.perf_counter()
    M = dtw.ssd_matrix(sub)
    t_matrix = time.perf_counter() - t0
    t0 = time.perf_counter()
    idx, dist = dtw_neighbours.ssd_neighbours(sub, args.k)
    t_knn = time.perf_counter() - t0
    np.fill_diagonal(M, np.inf)
    ref = np.array([np.lexsort((np.arange(len(sub)), M[i]))[: args.k] for i in range(len(sub))])
    same = np.array_equal(ref, idx)
    rel = float(np.max(np.abs(np.take_along_axis(M, ref, 1) - dist) / np.maximum(dist, 1e-300)))
    print_table(
        ["case", "exhaustive ssd_matrix", "ssd_neighbours", "speed-up", "same neighbours",
         "max rel. diff"],
        [[f"N={len(sub)}, K={args.k}", fmt_time(t_matrix), fmt_time(t_knn),
          f"{t_matrix / t_knn:.1f}x", "yes" if same else "NO", f"{rel:.1e}"]],
        title="exactness against the full matrix (same run)",
    )
    rows = []
    last = None
    for N in args.sizes:
        t0 = time.perf_counter()
        _, _, stats = dtw_neighbours.ssd_neighbours(frags[:N], args.k, return_stats=True)
        t = time.perf_counter() - t0
        last = (N, t)
        per_row = stats.mean(axis=0)
        rows.append([f"N={N}", fmt_time(t), f"{per_row[3]:.1f}", f"{per_row[5]:.1f}",
                     f"{per_row[5] - per_row[6]:.1f}", f"{t / N * 1e3:.2f} ms"])
    N, t = last
    est = t * (args.target / N) ** 2
    rows.append([f"N={args.target} (extrapolated, x N^2 from N={N})", fmt_time(est),
                 "-", "-", "-", "< 10 min " + ("ok" if est < 600 else "MISSED")])
    print_table(["case", "time", "reduced DPs/row", "DPs/row", "finished/row", "per row"], rows,
                title=f"K={args.k} nearest neighbours, Bandai-derived fragments")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
