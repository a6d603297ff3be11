"""DTW content matching and space-time interpolation benchmark (`app.motion.dtw`, sec. 4-5).

Synthetic, reproducible data at 66 dims (Bandai content features: 22 joints x 3),
squared-Euclidean local cost, no window. Peer: dtaidistance's C kernels, measured in the
same run on the same arrays, interleaved with ours (the machine's speed drifts).

Tables:

1. single pair, 120x120 and 240x240: ``ssd_path`` (cost *and* path) against
   ``dtw_ndim.distance(use_c=True)`` (cost only); target >= 5x faster;
2. all-pairs matrix of 60 and 300 fragments (100-140 frames): ``ssd_matrix`` against
   ``dtw_ndim.distance_matrix(parallel=True, use_c=True)`` (no pruning: it returns wrong
   results); target >= 10x faster; both checked to agree;
3. one space-time blend of two 200-frame fragments (``space_time_interpolate``, DTW
   included); target < 5 ms; plus ``blend_motions`` on two real takes for reference;
4. GFLOP/s of the local-cost products (2 Ti Tj D per pair) next to the machine's float64
   matrix-product rate, measured here;
5. numba compile time on the first call in a fresh process, with an empty on-disk cache
   and again with the cache the first process wrote.

Run: ``.venv/bin/python -m bench.bench_dtw [--quick]`` (about a minute and a half).

Latest runs (2026-12-18, two about an hour apart) on a host LLVM names ``znver3``:

==========================  =======================  =======================
case                        run 1 (matmul 54 GFLOP/  run 2 (matmul 67 GFLOP/
                            s, load average 1.5)     s, load average 0.1)
==========================  =======================  =======================
pair 120x120 (cost+path)    111 us, 6.6x             116 us, 7.3x
pair 240x240 (cost+path)    355 us, 7.9x             384 us, 8.1x
matrix 60 (1770 pairs)      88.7 ms, 10.8x           94.8 ms, 11.3x
matrix 300 (44850 pairs)    3.05 s, **7.7x** (5.4x   1.89 s, 14.7x (10.1x
                            in CPU time)             in CPU time)
==========================  =======================  =======================

So every target is met in the quiet run; in the first the 300-fragment matrix missed its
10x while the machine was busier.

Runs before (2026-12-18, two in a row, machine otherwise quiet, load average 0.4-0.9) on
another host of the same 2-vCPU kind: LLVM names its CPU ``znver1`` (first-generation Zen,
which runs each 256-bit AVX2 operation as two 128-bit halves) and the matmul rate is
34.5-34.8 GFLOP/s. The kernels reach 68-73 % of it on the matrices, but the scalar C peer
loses less on this CPU, so **every ratio target but the 240 x 240 pair is missed there**:

==========================  =================  =================  ===========
case                        ours               dtaidistance       speed-up
==========================  =================  =================  ===========
pair 120x120 (cost+path)    192-204 us         858-898 us         4.4-4.5x
pair 240x240 (cost+path)    642-699 us         3.25-3.62 ms       5.1-5.2x
matrix 60 (1770 pairs)      144-148 ms         1.12-1.14 s        7.6-7.9x
matrix 300 (44850 pairs)    3.40-3.46 s        27.7-28.8 s        8.0-8.5x
==========================  =================  =================  ===========

The figures below came from the hosts before.

Measured 2026-12-18 on this 2-core machine shared with other work (numba's OpenMP layer).
"CPU" is the speed-up in process CPU time (all threads), the work each contender did; the
wall speed-up also depends on how much of the shared machine each one got. Runs C and D
(the current kernels, one after the other): load average 3.2 and 2.3 at their starts,
float64 matmul 35.8 GFLOP/s on both cores, one core's BLAS at 512 x 66 x 512 35.7-35.8
GFLOP/s by CPU time. Runs A and B (earlier the same day, the current single-pair kernels
but the matrix in blocks of runs of fragments, one BLAS call per pair of runs and the
four-row recurrence): load 8.0 and 2.2 at their starts, matmul 23.5 and 37.7, one core's
BLAS 31.9 and 33.5.

==========================  ===  =======  ============  ========  ===  ======
case                        run  ours     dtaidistance  speed-up  CPU  target
==========================  ===  =======  ============  ========  ===  ======
pair 120x120 (cost+path)    C    95.9 us  630 us        6.6x      6.6  5x ok
pair 120x120 (cost+path)    D    93.8 us  647 us        6.9x      7.0  5x ok
pair 240x240 (cost+path)    C    312 us   2.44 ms       7.8x      7.8  5x ok
pair 240x240 (cost+path)    D    309 us   2.46 ms       7.9x      7.9  5x ok
matrix 60 (1770 pairs)      C    126 ms   1.53 s        12.1x     8.8  10x ok
matrix 60 (1770 pairs)      D    123 ms   1.13 s        9.2x      9.2  MISSED
matrix 300 (44850 pairs)    C    2.75 s   27.5 s        10.0x     9.4  10x ok
matrix 300 (44850 pairs)    D    2.92 s   24.9 s        8.5x      9.5  MISSED
matrix 60, blocks of runs   A    232 ms   1.70 s        7.3x      7.6  MISSED
matrix 60, blocks of runs   B    90 ms    1.11 s        12.3x     7.9  10x ok
matrix 300, blocks of runs  A    2.94 s   30.1 s        10.2x     8.4  10x ok
matrix 300, blocks of runs  B    2.92 s   41.0 s        14.0x     8.5  10x ok
==========================  ===  =======  ============  ========  ===  ======

Before (same day, load 3-7, the earlier kernels): pair 4.1x / 4.7x, matrix 8.7x / 9.6x.
The pair gained 1.4-1.6x from one numba call per pair and the ``_gram_cols`` products
(28-33 GFLOP/s on one core against 19-21 for ``_gram_rows``). The matrix gained 7-9 % of
CPU time from the four-lane recurrence (`app.motion.dtw_lanes`: 0.42 ns per cell against
1.25), its CPU speed-up going from 7.6-8.5x to 8.8-9.5x. Share of the CPU time spent at one
core's BLAS rate (the product flops over CPU seconds): pairs 56-57 % / 68-69 %, matrices
77-80 % / 83-84 %. The matrix target is at the limit of exact float64 products: the peer
spends about 42 ns of CPU per cell and the 66-dim products alone take 3.4-3.8 ns per cell
at BLAS's rate, so even a free recurrence would give about 11x in CPU time, and the wall
figure swings with the machine's load around the CPU figure (8.5x to 12.1x in two runs in
a row). Tried for the matrix and dropped (slower or no gain, by CPU time): per-row-of-pairs
tasks with ``_gram_cols`` tables kept in L2, per-fragment BLAS strips on the diagonal
runs, runs of 128-768 frames, the four-lane recurrence in place inside a wider block
product or on a copy of it (see the ``dtw`` module notes).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench.common import calls_for, fmt_time, interleaved, matmul_gflops, median, print_table

D = 66
REPO_ROOT = Path(__file__).resolve().parent.parent
BANDAI = REPO_ROOT.parent / "shared" / "data" / "bandai-namco-1" / "data"

COMPILE_SCRIPT = """
import json, time
t0 = time.perf_counter()
import numpy as np
from app.motion import dtw, interpolation
t1 = time.perf_counter()
rng = np.random.default_rng(0)
X, Y = rng.normal(size=(50, 66)), rng.normal(size=(60, 66))
dtw.ssd_path(X, Y)
t2 = time.perf_counter()
dtw.ssd_matrix([X, Y, X[:30]])
t3 = time.perf_counter()
interpolation.space_time_interpolate(X, Y, 0.3)
t4 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "ssd_path": t2 - t1, "ssd_matrix": t3 - t2,
                  "interpolate": t4 - t3, "layer": dtw.threading_layer()}))
"""


def walks(rng: np.random.Generator, lengths, dims: int = D) -> list[np.ndarray]:
    """Smooth random fragments: cumulative sums of Gaussian steps."""
    return [np.cumsum(rng.normal(scale=0.1, size=(int(T), dims)), axis=0) for T in lengths]


#: The machine's float64 matmul rate, measured at the start of the run, and one core's BLAS
#: rate at the matrix kernel's block shape (CPU time of a single-threaded call).
PEAK = [float("nan")]
CORE = [float("nan")]


def timed_rounds(fns, *, repeats: int, warmup: int = 1, inner: int | None = None):
    """Like ``bench.common.interleaved``, but each sample is (wall seconds, CPU seconds).

    CPU time is the process's (all threads): on a shared, oversubscribed machine it says how
    much work a contender did, while the wall time also says how much of the machine it got.
    """
    for fn in fns.values():
        for _ in range(warmup):
            fn()
    counts = {k: inner or calls_for(fn) for k, fn in fns.items()}
    out = {k: ([], []) for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            n = counts[k]
            c0, t0 = time.process_time(), time.perf_counter()
            for _ in range(n):
                fn()
            out[k][0].append((time.perf_counter() - t0) / n)
            out[k][1].append((time.process_time() - c0) / n)
    return {k: (median(w), median(c)) for k, (w, c) in out.items()}


def core_blas_gflops(rows: int = 512, repeats: int = 20) -> float:
    """One core's float64 product rate at (rows, D) x (D, rows), by CPU time, BLAS on 1 thread."""
    from threadpoolctl import threadpool_limits

    rng = np.random.default_rng(1)
    A, B = rng.normal(size=(rows, D)), rng.normal(size=(rows, D))
    C = np.empty((rows, rows))
    with threadpool_limits(limits=1, user_api="blas"):
        np.matmul(A, B.T, out=C)
        c0 = time.thread_time()
        for _ in range(repeats):
            np.matmul(A, B.T, out=C)
        return 2.0 * rows * rows * D * repeats / (time.thread_time() - c0) / 1e9


def gflops(pair_cells: float, seconds: float) -> float:
    return 2.0 * pair_cells * D / seconds / 1e9


def bench_pairs(rng, repeats: int) -> list[list[str]]:
    from dtaidistance import dtw_ndim

    from app.motion import dtw

    rows = []
    for T in (120, 240):
        X, Y = walks(rng, (T, T))
        ours_cost = dtw.ssd(X, Y, normalise=False)
        peer_cost = dtw_ndim.distance(X, Y, use_c=True) ** 2
        s = timed_rounds(
            {
                "ours": lambda X=X, Y=Y: dtw.ssd_path(X, Y),
                "peer": lambda X=X, Y=Y: dtw_ndim.distance(X, Y, use_c=True),
            },
            repeats=repeats,
        )
        (ours, ours_cpu), (peer, peer_cpu) = s["ours"], s["peer"]
        rows.append(
            [
                f"pair {T}x{T}",
                fmt_time(ours),
                fmt_time(peer),
                f"{peer / ours:.1f}x",
                ">= 5x " + ("ok" if peer / ours >= 5 else "MISSED"),
                f"{peer_cpu / ours_cpu:.1f}x",
                f"{gflops(T * T, ours):.1f}",
                f"{gflops(T * T, ours) / PEAK[0]:.0%}",
                f"{gflops(T * T, ours_cpu) / CORE[0]:.0%}",
                f"{abs(ours_cost - peer_cost) / peer_cost:.1e}",
            ]
        )
    return rows


def bench_matrices(rng, sizes, repeats: int) -> list[list[str]]:
    from dtaidistance import dtw_ndim

    from app.motion import dtw

    rows = []
    for N in sizes:
        seqs = walks(rng, rng.integers(100, 141, size=N))
        lengths = np.array([len(s) for s in seqs], dtype=float)
        cells = (np.outer(lengths, lengths).sum() - (lengths**2).sum()) / 2
        n_rep = repeats if N <= 100 else 1
        s = timed_rounds(
            {
                "ours": lambda seqs=seqs: dtw.ssd_matrix(seqs, normalise=False),
                "peer": lambda seqs=seqs: dtw_ndim.distance_matrix(seqs, parallel=True, use_c=True),
            },
            repeats=n_rep,
            warmup=1 if N <= 100 else 0,
            inner=1,
        )
        ours_M = dtw.ssd_matrix(seqs, normalise=False)
        peer_M = (
            dtw_ndim.distance_matrix(seqs, parallel=True, use_c=True) ** 2 if N <= 100 else None
        )
        agree = "-"
        if peer_M is not None:
            iu = np.triu_indices(N, 1)
            agree = f"{np.max(np.abs(ours_M[iu] - peer_M[iu]) / peer_M[iu]):.1e}"
        (ours, ours_cpu), (peer, peer_cpu) = s["ours"], s["peer"]
        rows.append(
            [
                f"matrix {N} ({N * (N - 1) // 2} pairs)",
                fmt_time(ours),
                fmt_time(peer),
                f"{peer / ours:.1f}x",
                ">= 10x " + ("ok" if peer / ours >= 10 else "MISSED"),
                f"{peer_cpu / ours_cpu:.1f}x",
                f"{gflops(cells, ours):.1f}",
                f"{gflops(cells, ours) / PEAK[0]:.0%}",
                f"{gflops(cells, ours_cpu) / CORE[0]:.0%}",
                agree,
            ]
        )
    return rows


def bench_blend(rng, repeats: int) -> list[list[str]]:
    from app.motion import interpolation

    Xi, Xj = walks(rng, (200, 200), dims=D + 4)
    s = interleaved(
        {"blend": lambda: interpolation.space_time_interpolate(Xi, Xj, 0.3)}, repeats=repeats
    )
    t = median(s["blend"])
    rows = [
        [
            "space_time_interpolate 200+200 frames, 70 dims (DTW included)",
            fmt_time(t),
            "< 5 ms " + ("ok" if t < 5e-3 else "MISSED"),
        ]
    ]
    names = ["dataset-1_walk_normal_001.bvh", "dataset-1_walk_angry_001.bvh"]
    if all((BANDAI / n).is_file() for n in names):
        from app.motion import bvh

        mi, mj = (bvh.parse((BANDAI / n).read_text()) for n in names)
        s = interleaved(
            {"motions": lambda: interpolation.blend_motions(mi, mj, 0.3)},
            repeats=max(3, repeats // 2),
            inner=1,
        )
        rows.append(
            [
                f"blend_motions, Bandai walks {mi.n_frames}+{mj.n_frames} frames (with encode)",
                fmt_time(median(s["motions"])),
                "(reference)",
            ]
        )
    return rows


def bench_compile() -> list[list[str]]:
    rows = []
    with tempfile.TemporaryDirectory(prefix="numba-cache-") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for label in ("first process (empty cache)", "second process (cache on disk)"):
            out = subprocess.run(
                [sys.executable, "-c", COMPILE_SCRIPT],
                cwd=REPO_ROOT,
                env=env,
                capture_output=True,
                text=True,
                check=True,
            )
            r = json.loads(out.stdout.strip().splitlines()[-1])
            rows.append(
                [
                    label,
                    fmt_time(r["import"]),
                    fmt_time(r["ssd_path"]),
                    fmt_time(r["ssd_matrix"]),
                    fmt_time(r["interpolate"]),
                    r["layer"],
                ]
            )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench.bench_dtw", description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="60 fragments only, fewer repeats")
    parser.add_argument("--repeats", type=int, default=7, help="interleaved rounds (pairs)")
    args = parser.parse_args(argv)
    from app.motion import dtw

    rng = np.random.default_rng(2006)
    repeats = 3 if args.quick else args.repeats
    peak = matmul_gflops()
    PEAK[0] = peak
    CORE[0] = core_blas_gflops()
    print(
        f"numba threading layer: {dtw.threading_layer()}; float64 matmul: {peak:.1f} GFLOP/s; "
        f"one core's BLAS at 512 x {D} x 512: {CORE[0]:.1f} GFLOP/s (CPU time); "
        f"load average {os.getloadavg()[0]:.1f}\n"
    )
    headers = [
        "case", "ours", "dtaidistance", "speed-up", "target", "CPU speed-up", "GFLOP/s",
        "of matmul", "of core BLAS (CPU)", "rel. diff",
    ]
    print_table(headers, bench_pairs(rng, repeats), title="single pair (ours: cost + path)")
    sizes = (60,) if args.quick else (60, 300)
    print_table(headers, bench_matrices(rng, sizes, 3), title="all-pairs SSD matrix")
    print(
        f"(GFLOP/s counts the 2 Ti Tj D flops of the local-cost products per wall second; "
        f"matmul peak {peak:.1f}; 'of core BLAS (CPU)' is that count per CPU second of all "
        f"threads against one core's BLAS rate {CORE[0]:.1f}: the share of the work done at "
        f"the product rate)\n"
    )
    print_table(
        ["case", "median", "target"], bench_blend(rng, repeats * 3), title="space-time blend"
    )
    print_table(
        ["numba compile", "import", "ssd_path", "ssd_matrix", "interpolate", "layer"],
        bench_compile(),
        title="first calls in a fresh process",
    )
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
