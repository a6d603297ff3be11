"""Segmentation of a 60 s input against a large database, with and without the template
prefilter (`app.motion.template_filter`).

Database: ``--fragments`` (default 20,000) fragments generated from Bandai takes as
``bench.bench_knn`` does (content features of the takes cut into windows of 60-180
frames, time-warped 0.8-1.25x by a random monotone warp, Gaussian noise 0.02). Inputs:
``--cases`` (default 4) recordings of ``--seconds`` (default 60) at 30 fps, each pieces
of 90-240 frames of takes no fragment was cut from, concatenated, then warped and
perturbed the same way. Length bounds are the transfer's (0.5-3 times the fragment).

Per case, timed in the same run: the segmentation against the window candidates only
(`app.motion.template_filter.segment_prefiltered` without refinement), refined through the
database's K-NN graph by SSD (``-k``, default 10; the used fragments and their neighbours,
until nothing new is used), and refined through the graph and through the ``SNIPPET_K``
fragments of least SSD to each snippet of each result (what the transfer runs); against
every fragment; whether each prefiltered result is the same as the full one (snippets,
fragments and boundaries); the share of input frames the transfer's result matches to the
same fragment; the total cost of each prefiltered result over the full one (1 when it
finds the same optimum, > 1 when it misses the best fragment somewhere). The index
(summaries of every fragment) and the search data (``prepare_neighbours``) are timed on
their own; the graph (``dtw_neighbours.ssd_neighbours``, what the matching job computes once
per database) is built, or read from ``--graph`` FILE when a run before wrote it there.

Latest run (2026-12-18, another host: LLVM ``znver3``, matmul 38 GFLOP/s at the start of
the run, 61-75 earlier the same hour; load average 0.1-0.8), ``--cases 3``, the graph read
from a file that the same ``ssd_neighbours`` call built in 552 s; index 0.77 s, search data
6.45 s (once per database):

==========================  ===========  =============  ==============  ===========
20,000 fragments            candidates   time           cost / optimum  same result
==========================  ===========  =============  ==============  ===========
window candidates only      987-1,162    3.0-4.0 s      1.009-1.022     0 of 3
refined through the graph   147-162      3.6-4.0 s      1.0009-1.0113   0 of 3
graph + snippets            289-348      **7.0-8.6 s**  1.0000          **3 of 3**
every fragment (peer)       20,000       69-92 s
==========================  ===========  =============  ==============  ===========

So the same result in every case, but the time target (< 5 s) is missed by 40-70 %. Most
of the extra time is the exact searches for the snippets (18 a round, 3-4 s in all): a
snippet of a held-out take is farther from its best fragments than a fragment from its
neighbours, so the box bounds skip 51-64 % of the candidates (91 % between fragments) and
about 6,000 reduced DPs run a query (486 a fragment). Tried, in scripts around the same
generator (interleaved on the same 3 cases): 10 fragments a snippet missed case 2 (cost
1.0005: the optimum splits two snippets 15 frames from where any result did); 4 or 2
window candidates a window first, 4.9-6.7 s, missed case 0 (cost 1.0025); without the
graph, 5.5-8.2 s, the same 3 of 3; an upper limit on each search (1.25 or 1.5 times the
snippet's current cost, so that it prunes from the first candidate) saved nothing.

Before, with the graph refinement only (2026-12-18, machine otherwise quiet, load average 0.3-1.9,
but slower than in the runs below: matmul 36 GFLOP/s against 78), ``--cases 3``, the graph
read from a file that the same ``ssd_neighbours`` call built in 765 s:

* 20,000 fragments: window candidates 987-1,162, segmentation against them 4.5-5.8 s
  (cost 0.9-2.2 % above the optimum); refined, 147-162 final candidates, **5.5-6.4 s** in
  all, cost 0.09-1.1 % above the optimum, 71-86 % of the input frames on the same
  fragment; every fragment 116-124 s. The same result in **0 of 3** cases: the target
  (< 5 s, same result) is not met, on this slower machine not even in time.
  The fragments the optimum uses but the refined result misses are not among the
  neighbours of what it used (two hops of the graph, 342-398 candidates, found none of
  them either: cost 0.09-0.18 % above); 4, 16 or 32 window candidates per window instead
  of 8 gave 0.49-1.6 %, 0-1.1 % and 0-0.04 % above the optimum (the same result in 1 of 2
  cases with 16 and 32, at 8.5-17 s). Window candidates in float32 products, refined in
  float64, gave the same refined results in 4.6-5.6 s in all.
* 5,000 fragments (3 cases, same generator, two runs): window candidates only 1.4-3.5 s,
  the same result in 0 of 3 (0.4-0.7 % above); refined the same result in **3 of 3**,
  adding 0.4-0.7 s; every fragment 27-36 s.
* 2,000 fragments (1 case): windows only 2.4 s, 0.06 % above; refined 3.2 s, the same
  result; every fragment 15.9 s.

The two-hop, per-window and float32 figures and the 5,000 runs came from scripts around
the same generator and functions, not from this bench's table.

Before the refinement, on the machine otherwise quiet and fast (2026-12-18, ``--cases 2``,
load average 2-3, matmul 78 GFLOP/s): 20,000 fragments, index 0.44 s; candidates
987-1,162 per input; prefiltered 2.55-2.90 s against 64-65 s for every fragment (22-26x);
the same result in 0 of 2 cases: 65-75 % of the input frames on the same fragment, total
cost 0.9-2.2 % above the optimum.

Earlier figures (one machine with 2 shared cores, loaded by other test runs at the time;
load average 7-12, matmul 12-28 GFLOP/s):

* 20,000 fragments (2.26 M frames), index 0.8 s: candidates 900-1,190 per input;
  prefiltered 3.4-24 s against 99-513 s for every fragment (16-59x); the same result in
  0 of 6 cases: 59-94 % of the input frames on the same fragment, total cost 0.3-2.3 %
  above the optimum. Target (< 5 s, same result) not met.
* 2,000 fragments: prefiltered 2.0-8.2 s against 12-59 s; the same result in 2 of 3 cases
  (the third +0.45 % cost). With 32 fragments per window the third matched too (7.4 s);
  adding, per snippet of the prefiltered result, its 64 nearest fragments by summary and
  segmenting again changed nothing.

The misses are near-duplicates: generated fragments cut from the same takes differ by
their warp and noise, and the summary cannot tell which of them the DP prefers.

Run: ``.venv/bin/python -m bench.bench_segment_large [--fragments 20000] [--cases 4]
[--graph /tmp/graph-20000.npz]`` (without a stored graph a 20,000 run first spends 10-13
minutes on it).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from app.motion.dtw_neighbours import prepare_neighbours, ssd_neighbours
from app.motion.segmentation import segment
from app.motion.template_filter import (
    DEFAULT_PER_WINDOW,
    SNIPPET_K,
    build_index,
    segment_prefiltered,
)
from bench.bench_knn import BANDAI, make_fragments, warp_and_perturb
from bench.common import fmt_time, matmul_gflops, print_table

MIN_RATIO, MAX_RATIO = 0.5, 3.0


def _features(files) -> list[np.ndarray]:
    from app.motion import bvh, pose

    return [pose.content_features(pose.encode(bvh.parse(f.read_text()))) for f in files]


def make_input(takes, frames: int, rng: np.random.Generator) -> np.ndarray:
    """Pieces of 90-240 frames of ``takes``, concatenated, warped and perturbed."""
    pieces, n = [], 0
    while n < 1.3 * frames:  # the warp may shorten it by up to 0.8x
        F = takes[int(rng.integers(len(takes)))]
        L = int(rng.integers(90, 241))
        if F.shape[0] <= L:
            continue
        a = int(rng.integers(F.shape[0] - L))
        pieces.append(F[a : a + L])
        n += L
    Y = warp_and_perturb(np.concatenate(pieces), rng)[:frames]
    assert len(Y) == frames
    return Y


def same_fragment_share(a, b, T: int) -> float:
    fa, fb = np.empty(T, np.int64), np.empty(T, np.int64)
    for seg, out in ((a, fa), (b, fb)):
        for s in seg.snippets:
            out[s.input_start : s.input_end] = s.fragment
    return float(np.mean(fa == fb))


def total(seg) -> float:
    return float(sum(s.cost for s in seg.snippets))


def _key(seg) -> list[tuple[int, int, int]]:
    return [(s.input_start, s.input_end, s.fragment) for s in seg.snippets]


def _graph(frags, args) -> tuple[np.ndarray, bool]:
    """The database's K-NN graph by SSD (``ssd_neighbours``; what the matching job stores),
    read from ``--graph`` when that file exists (it names the database), else computed and
    written there; and whether it was computed."""
    from pathlib import Path

    path = Path(args.graph) if args.graph else None
    tag = np.array([len(frags), args.seed, args.k, sum(len(f) for f in frags)])
    if path is not None and path.exists():
        with np.load(path) as z:
            if np.array_equal(z["tag"], tag):
                return z["near"], False
    near = ssd_neighbours(frags, args.k)[0]
    if path is not None:
        np.savez(path, near=near, tag=tag)
    return near, True


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--fragments", type=int, default=20_000)
    ap.add_argument("--cases", type=int, default=4)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--per-window", type=int, default=DEFAULT_PER_WINDOW)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("-k", type=int, default=10, help="neighbours a fragment in the graph")
    ap.add_argument("--graph", help="a .npz file to keep the neighbour graph in between runs")
    args = ap.parse_args(argv)

    rng = np.random.default_rng(args.seed)
    files = sorted(BANDAI.glob("*.bvh"))
    order = rng.permutation(len(files))
    held_out = [files[k] for k in order[:20]]
    database_takes = [files[k] for k in order[20:]]
    t0 = time.perf_counter()
    frags = make_fragments(_features(database_takes), args.fragments, rng)
    inputs = _features(held_out)
    print(
        f"database: {len(frags)} fragments, {sum(len(f) for f in frags):,} frames, from "
        f"{len(database_takes)} takes; inputs from {len(held_out)} other takes "
        f"(generated in {time.perf_counter() - t0:.1f} s); matmul {matmul_gflops():.0f} GFLOP/s"
    )
    t0 = time.perf_counter()
    index = build_index(frags)
    print(f"index (summaries of every fragment): {fmt_time(time.perf_counter() - t0)}")
    t0 = time.perf_counter()
    search = prepare_neighbours(frags)
    print(f"search data (bounds of every fragment): {fmt_time(time.perf_counter() - t0)}")

    t0 = time.perf_counter()
    near, computed = _graph(frags, args)
    t_graph = time.perf_counter() - t0
    graph = f"built in {fmt_time(t_graph)}" if computed else f"read from {args.graph}"
    T = int(round(args.seconds * 30))
    rows, same = [], {}
    options = dict(min_ratio=MIN_RATIO, max_ratio=MAX_RATIO)
    for case in range(args.cases):
        Y = make_input(inputs, T, rng)
        segment(Y[:60], frags[:50], **options)  # compiled
        segment_prefiltered(Y[:60], frags[:50], build_index(frags[:50]),
                            search=prepare_neighbours(frags[:50]), **options)
        runs = {}
        for name, kwargs in (("windows", {}), ("graph", {"neighbours": near}),
                             ("graph + snippets", {"neighbours": near, "search": search})):
            t0 = time.perf_counter()
            runs[name] = (segment_prefiltered(Y, frags, index, per_window=args.per_window,
                                              **kwargs, **options), time.perf_counter() - t0)
        t0 = time.perf_counter()
        full = segment(Y, frags, **options)
        t_full = time.perf_counter() - t0
        row = [str(case)]
        for name, (seg, t) in runs.items():
            identical = _key(seg) == _key(full)
            same[name] = same.get(name, 0) + identical
            row += [f"{len(seg.candidates):,}", fmt_time(t), f"{total(seg) / total(full):.4f}",
                    "yes" if identical else "no"]
        product, t_product = runs["graph + snippets"]  # what the transfer runs
        row += [f"{same_fragment_share(product, full, T):.0%}", fmt_time(t_full),
                f"{t_full / t_product:.0f}x", str(len(full.snippets))]
        rows.append(row)
    headers = ["case"]
    for name in runs:
        headers += [f"{name}: cand.", "time", "cost ratio", "same"]
    print_table(
        headers + ["same fragment", "all fragments", "speed-up", "snippets"],
        rows,
        title=f"\n{args.seconds:g} s input against {len(frags):,} fragments (per window "
        f"{args.per_window}, graph K = {args.k} {graph}, {SNIPPET_K} fragments a snippet; "
        "target: prefiltered < 5 s, same result)",
    )  # fmt: skip
    print("same result: " + ", ".join(f"{name} {n} of {args.cases}" for name, n in same.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
