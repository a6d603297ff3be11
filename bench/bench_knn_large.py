"""Exact K nearest content neighbours at library scale: ``dtw_neighbours.ssd_neighbours`` on
20,000 generated fragments, with its exactness checked on a 1,000-fragment subset.

Database: the generator of ``bench.bench_segment_large`` (Bandai takes less 20 held out,
content features cut into windows of 60-180 frames, time-warped 0.8-1.25x by a random
monotone warp, Gaussian noise 0.02), ``--fragments`` of them (default 20,000).

Tables:

1. exactness on the first ``--check`` fragments (default 1,000): the neighbours read off
   the exhaustive ``ssd_matrix`` (ties by index) against ``ssd_neighbours``, both timed in
   the same run (the matrix is the peer);
2. the K-NN of every fragment of the database (K = ``-k``, default 10), rows in blocks;
   ``--max-minutes`` (default 10) stops after the block that passes it and the time of all
   rows is extrapolated from the rows done (the rows are in generation order, which is
   random). Per row: candidates skipped by the box bounds and by the frame bound, reduced
   DPs started and abandoned, exact DPs started and abandoned, and the exact DP cells as a
   share of the all-pairs cells. CPU time over wall time says how many cores worked.

Figures (one machine with 2 cores; numba threads 2). Latest runs (2026-12-18, on a host
LLVM names ``znver3``, machine otherwise quiet, load average 0.3-2.1), before and after the
cascade kernels took the query and the candidate side apart (for
``nearest_fragments``); per-row counters identical in both:

======================================  ===========================================
                                        kernels before / after the split
======================================  ===========================================
exactness, N = 1,000, K = 10            ``ssd_matrix`` 19.7 s / 22.2 s,
                                        ``ssd_neighbours`` 8.0 s / 10.2 s (2.5x /
                                        2.2x); same neighbours: yes / yes
N = 20,000 (2.26 M frames, 66 values)   all rows in **566 s / 560 s** (35.6 / 36.1
                                        rows/s, CPU / wall 1.83 / 1.84): **target
                                        (< 10 min) met**, by 6-7 %
per row of 20,000 candidates            90.6 % skipped by the box bounds, 6.9 % by the
                                        frame bound; 486 reduced DPs (431 abandoned);
                                        65 exact DPs (28 abandoned); exact DP cells 0.32 %
======================================  ===========================================

An A/B of the two kernels in one process (8,000 fragments, 8 x 256 rows, interleaved, the
same neighbours): 25.5-39.7 rows per CPU second after, 32.8-39.7 before, median ratio
0.96, within the spread of the rounds.

The run before (2026-12-18), with the
reduced DP on the exact DP's kernel (products in register blocks, four rows of the
recurrence at once, norms shrunk by ``REDUCED_SHRINK``): 1.4-1.7x the rows per CPU second
of the one-row difference-form DP on 8,000 fragments (A/B of the two modules in one
process, 2 x 256 rows, same neighbours). The machine was otherwise quiet (load average
0.6-1.9) but slower than a few hours before: a 1,024^2 matmul
(``bench.common.matmul_gflops``) ran at 33 GFLOP/s against 78, and the peer matrix on the
same 1,000 fragments took 33.8 s against 16.1 s:

======================================  ===========================================
exactness, N = 1,000, K = 10            ``ssd_matrix`` 33.8 s, ``ssd_neighbours`` 12.2 s
                                        (2.8x; before 1.6x); same neighbours:
                                        yes; max rel. diff 4.8e-14
N = 20,000 (2.26 M frames, 66 values)   19,200 rows in 728 s (guard 12 min), 26.6 rows/s,
                                        CPU / wall 1.84; all rows 758 s extrapolated:
                                        **target (< 10 min) missed by 26 % on this
                                        slower machine**
per row of 20,000 candidates            90.7 % skipped by the box bounds, 6.9 % by the
                                        frame bound; 484 reduced DPs (429 abandoned);
                                        65 exact DPs (28 abandoned); exact DP cells 0.32 %
======================================  ===========================================

A few hours before, every row done (``--max-minutes 12``), the machine otherwise quiet (load
average 0.4-1.9), with the end cells' bound from the principal coordinates (4-6 % less
time per row on 8,000 fragments in an A/B of the two modules in one process) and the
one-row reduced DP:

======================================  ===========================================
exactness, N = 1,000, K = 10            ``ssd_matrix`` 16.1 s, ``ssd_neighbours`` 10.3 s
                                        (1.6x); same neighbours: yes; max rel. diff 4.8e-14
N = 20,000 (2.26 M frames, 66 values)   all 20,000 rows in **661 s** (prepare 3.7 s),
                                        30.4 rows/s, CPU / wall 1.87: **target (< 10 min)
                                        missed by 10 %**
per row of 20,000 candidates            90.6 % skipped by the box bounds, 6.9 % by the
                                        frame bound; 486 reduced DPs (431 abandoned);
                                        65 exact DPs (28 abandoned); exact DP cells 0.32 %
======================================  ===========================================

The run before (load average 1.0-2.4):

======================================  ===========================================
exactness, N = 1,000, K = 10            ``ssd_matrix`` 15.2 s, ``ssd_neighbours`` 10.1 s
                                        (1.5x); same neighbours: yes; max rel. diff 4.8e-14
N = 20,000 (2.26 M frames, 66 values)   14,848 rows in 485 s (guard 8 min), 30.8 rows/s,
                                        CPU / wall 1.89; all rows 652 s extrapolated:
                                        **target (< 10 min) missed by 9 %**
per row of 20,000 candidates            91.0 % skipped by the box bounds, 6.6 % by the
                                        frame bound; 485 reduced DPs (430 abandoned);
                                        65 exact DPs (28 abandoned); exact DP cells 0.32 %
                                        of the all-pairs cells
======================================  ===========================================

The run before the branch-free box distances (load average 2.6-4.3): 1,000 fragments
24.0 s against the matrix's 29.5 s (1.2x), same neighbours; 20,000: 12.0 rows/s at CPU /
wall 1.20, 1,672 s extrapolated from 5,888 rows. Interleaved on the same 2 x 128 rows of
20,000, the branch-free distances gave 16.1-16.4 rows per CPU second against 10.1 before
(same counters, same neighbours).

Tried on 8,000 fragments (A/B of two module versions in one process, 256 rows, 3 rounds
each, same neighbours) and not kept: the reduced DP's frame distances in product form,
(1 - 1e-12)(|a|^2 + |b|^2) - 2 a.b, 40 % slower than the difference form, which vectorises
better; a first reduced DP on 8 of the 16 coordinates before the full one, 19 % slower
(too few candidates stop at the cheaper pass to pay for it).

Earlier measurements (same database): with 8 principal coordinates instead of 16, 3,000
fragments ran at 16.5 rows/s with 150 exact DPs a row (16: 21.9 rows/s, 38 exact DPs);
8 box segments instead of 4 cost more than they pruned (18 against 28 rows per CPU
second); bounding the rows below each DP row added about 10 %. The frame bound against 16
finer boxes halved the reduced DPs on 20,000 (461 to 254 a row) but ran 2.2x slower (10.1
against 4.7 rows per CPU second, 128 rows twice, interleaved): the frame bound itself then
dominates; with the branch-free distances it was still slower (13.1-13.7 against
14.9-15.7 rows per CPU second). At about 16 rows per CPU second, 20,000 rows take about
1,250 CPU seconds: two idle cores are needed to come near 10 minutes. The first 20,000 run
(before that bound, load average 4-6) did 5.7 rows/s at CPU / wall 0.62, 3,537 s
extrapolated. On 3,000 fragments, with the final K-th best known from the start, 202
candidates a row would still pass the frame bound (218 did): the candidate order is close
to ideal; what is left is the bounds' looseness against near-duplicate fragments (the
isotropic noise of the generator is invisible to box and principal-coordinate bounds)
and the bounds' own cost (the frame bound and the reduced DPs).

Run: ``.venv/bin/python -m bench.bench_knn_large [--fragments 20000] [--check 1000]
[-k 10] [--max-minutes 10]``.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from bench.bench_knn import BANDAI, make_fragments
from bench.bench_segment_large import _features
from bench.common import fmt_time, print_table

BLOCK_ROWS = 256


def database(n: int, seed: int) -> list[np.ndarray]:
    """The fragments of ``bench.bench_segment_large``'s database (same seed, same draws)."""
    rng = np.random.default_rng(seed)
    files = sorted(BANDAI.glob("*.bvh"))
    order = rng.permutation(len(files))
    return make_fragments(_features([files[k] for k in order[20:]]), n, rng)


def exactness(frags: list[np.ndarray], k: int) -> list[str]:
    from app.motion import dtw, dtw_neighbours

    t0 = time.perf_counter()
    M = dtw.ssd_matrix(frags)
    t_matrix = time.perf_counter() - t0
    t0 = time.perf_counter()
    idx, dist = dtw_neighbours.ssd_neighbours(frags, k)
    t_knn = time.perf_counter() - t0
    np.fill_diagonal(M, np.inf)
    n = len(frags)
    ref = np.array([np.lexsort((np.arange(n), M[i]))[:k] for i in range(n)])
    same = np.array_equal(ref, idx)
    rel = float(np.max(np.abs(np.take_along_axis(M, ref, 1) - dist) / np.maximum(dist, 1e-300)))
    return [f"N={n:,}, K={k}", fmt_time(t_matrix), fmt_time(t_knn), f"{t_matrix / t_knn:.1f}x",
            "yes" if same else "NO", f"{rel:.1e}"]


def large(frags: list[np.ndarray], k: int, max_minutes: float):
    from app.motion import dtw_neighbours

    t0, c0 = time.perf_counter(), time.process_time()
    data = dtw_neighbours.prepare_neighbours(frags)
    t_prep = time.perf_counter() - t0
    N = data.n
    stats, done = [], 0
    while done < N and time.perf_counter() - t0 < 60 * max_minutes:
        rows = np.arange(done, min(done + BLOCK_ROWS, N))
        _, _, st = dtw_neighbours.ssd_neighbours(data, k, rows=rows, return_stats=True)
        stats.append(st)
        done = int(rows[-1]) + 1
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    st = np.concatenate(stats)
    per = st.mean(axis=0)
    L = data.lengths.astype(np.float64)
    all_cells = float(L[:done].sum() * (L.sum()) - (L[:done] ** 2).sum()) / done
    total = t_prep + (wall - t_prep) * N / done
    return {
        "rows": done, "N": N, "wall": wall, "prep": t_prep, "cpu/wall": cpu / wall,
        "total": total, "per": per, "cells share": per[7] / all_cells,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--fragments", type=int, default=20_000)
    ap.add_argument("--check", type=int, default=1000)
    ap.add_argument("-k", type=int, default=10)
    ap.add_argument("--max-minutes", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    import numba

    from app.motion import dtw, dtw_neighbours

    t0 = time.perf_counter()
    frags = database(max(args.fragments, args.check), args.seed)
    print(f"database: {len(frags):,} fragments, {sum(len(f) for f in frags):,} frames of "
          f"{frags[0].shape[1]} values (generated in {time.perf_counter() - t0:.1f} s); "
          f"numba threads {numba.get_num_threads()}, load average "
          f"{' '.join(f'{v:.1f}' for v in os.getloadavg())}")
    dtw_neighbours.ssd_neighbours(frags[:50], 3)  # compile
    dtw.ssd_matrix(frags[:10])
    if args.check:
        print_table(["case", "exhaustive ssd_matrix", "ssd_neighbours", "speed-up",
                     "same neighbours", "max rel. diff"], [exactness(frags[: args.check], args.k)],
                    title="\nexactness against the full matrix (same run)")
    r = large(frags[: args.fragments], args.k, args.max_minutes)
    per = r["per"]
    cand = per[0]
    print_table(
        ["N", "rows done", "time", "all rows", "rows/s", "cpu/wall", "boxes skip", "frame skip",
         "reduced DPs (abandoned)", "exact DPs (abandoned)", "cells vs all pairs"],
        [[f"{r['N']:,}", f"{r['rows']:,}", fmt_time(r["wall"]),
          fmt_time(r["total"]) + ("" if r["rows"] == r["N"] else " (extrapolated)"),
          f"{r['rows'] / (r['wall'] - r['prep']):.1f}", f"{r['cpu/wall']:.2f}",
          f"{per[1] / cand:.2%}", f"{per[2] / cand:.2%}", f"{per[3]:.1f} ({per[4]:.1f})",
          f"{per[5]:.1f} ({per[6]:.1f})", f"{r['cells share']:.3%}"]],
        title=f"\nK={args.k} nearest neighbours of every fragment (prepare {fmt_time(r['prep'])};"
        f" target < 10 min: {'met' if r['total'] < 600 else 'MISSED'})",
    )
    print(f"load average at the end: {' '.join(f'{v:.1f}' for v in os.getloadavg())}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
