"""Segmentation of a 60 s input against a large database, with and without the template
prefilter (`app.motion.template_filter`).

Database: ``--fragments`` (default 20,000) fragments generated from Bandai takes as
``bench.bench_knn`` does (content features of the takes cut into windows of 60-180
frames, time-warped 0.8-1.25x by a random monotone warp, Gaussian noise 0.02). Inputs:
``--cases`` (default 4) recordings of ``--seconds`` (default 60) at 30 fps, each pieces
of 90-240 frames of takes no fragment was cut from, concatenated, then warped and
perturbed the same way. Length bounds are the transfer's (0.5-3 times the fragment).

Per case: the segmentation against every fragment and against the prefilter's
candidates, timed in the same run (the prefilter's time includes choosing the
candidates); whether the two results are the same (snippets, fragments and boundaries);
the share of input frames matched to the same fragment; the total cost of the prefiltered
result over the full one (1 when it finds the same optimum, > 1 when it misses the best
fragment somewhere). The index (summaries of every fragment, built once per database)
is timed on its own.

Figures on the machine otherwise quiet (2026-12-18, ``--cases 2``, load average 2-3 from
the run's own start, matmul 78 GFLOP/s): 20,000 fragments, index 0.44 s; candidates
987-1,162 per input; prefiltered **2.55-2.90 s** against 64-65 s for every fragment
(22-26x), so the time target holds there; the same result in 0 of 2 cases: 65-75 % of the
input frames on the same fragment, total cost 0.9-2.2 % above the optimum.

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

Run: ``.venv/bin/python -m bench.bench_segment_large [--fragments 20000] [--cases 4]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from app.motion.segmentation import segment
from app.motion.template_filter import DEFAULT_PER_WINDOW, build_index, window_candidates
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--fragments", type=int, default=20_000)
    ap.add_argument("--cases", type=int, default=4)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--per-window", type=int, default=DEFAULT_PER_WINDOW)
    ap.add_argument("--seed", type=int, default=0)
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

    T = int(round(args.seconds * 30))
    rows, same = [], 0
    for case in range(args.cases):
        Y = make_input(inputs, T, rng)
        segment(Y[:60], frags[:50], min_ratio=MIN_RATIO, max_ratio=MAX_RATIO)  # compiled
        t0 = time.perf_counter()
        cand = window_candidates(Y, index, per_window=args.per_window)
        pre = segment(Y, frags, min_ratio=MIN_RATIO, max_ratio=MAX_RATIO, candidates=cand)
        t_pre = time.perf_counter() - t0
        t0 = time.perf_counter()
        full = segment(Y, frags, min_ratio=MIN_RATIO, max_ratio=MAX_RATIO)
        t_full = time.perf_counter() - t0
        identical = [(s.input_start, s.input_end, s.fragment) for s in pre.snippets] == [
            (s.input_start, s.input_end, s.fragment) for s in full.snippets
        ]
        same += identical
        rows.append([
            str(case), f"{len(cand):,}", fmt_time(t_pre), fmt_time(t_full),
            f"{t_full / t_pre:.0f}x", str(len(full.snippets)), "yes" if identical else "no",
            f"{same_fragment_share(pre, full, T):.0%}", f"{total(pre) / total(full):.4f}",
        ])  # fmt: skip
    print_table(
        ["case", "candidates", "prefiltered", "all fragments", "speed-up", "snippets",
         "same result", "same fragment", "cost ratio"],
        rows,
        title=f"\n{args.seconds:g} s input against {len(frags):,} fragments "
        f"(per window {args.per_window}; target: prefiltered < 5 s, same result)",
    )  # fmt: skip
    print(f"same result in {same} of {args.cases} cases")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
