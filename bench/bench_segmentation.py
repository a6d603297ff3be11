"""Connected-word segmentation benchmark (paper eq. 8-11, `app.motion.segmentation`).

Synthetic, reproducible data at 66 dims (the width of Bandai content features, 22 joints
x 3): each *content* is a smooth random curve of ~120 frames (100-140); a *style
variant* of a content adds a constant posture offset, scales the amplitude and adds
noise. The input (T = 3,600 frames by default) concatenates variants that are not in the
database (a held-out style), each time-warped by a factor in [0.7, 1.3].

Rows:

- 60 fragments (one variant of each of 60 contents), ΣT_j ≈ 7,200;
- 600 fragments (10 variants of each of 60 contents), ΣT_j ≈ 72,000;
- 600 fragments with float32 frame products (``precision="float32"``);
- 600 fragments matched against the 60 medoids of their content groups;

each with the time (best of ``--repeats`` after a warm-up), DP cells per second and the
accuracy: the fraction of input pieces recovered with the right content and both
boundaries within ±2 frames. Then peak memory (tracemalloc, fixed block height) for
growing T and ΣT_j, next to what one T x ΣT_j float64 table would need.

Real data (``tests/motion/test_segmentation.py::test_recovers_bandai_clips_of_a_held_out_style``,
run with the real-data tests): whole Bandai bow, bye and guide ``_001`` clips of one
held-out style concatenated (12 styles x 2 orders = 24 inputs, 2-3 boundaries each)
against the 33 clips of the 11 other styles, ``max_ratio`` 3 as in the transfer, scored
by `app.motion.segmentation_scoring` (right content sequence; each boundary inside the
standing pause between two clips, or within 3 frames of it):

================================  ==============  ==================
features                          right sequence  and every boundary
================================  ==============  ==================
plain charted content features    13 / 24         9 / 24
learned content metric            19 / 24         13 / 24
================================  ==============  ==================

Four of the misses (normal and not-confident styles, both orders) are clips that alone
are nearest a fragment of another content; the test's notes list what else was measured.

Run: ``.venv/bin/python -m bench.bench_segmentation [--frames 3600] [--repeats 3]``.
"""

from __future__ import annotations

import argparse
import time
import tracemalloc

import numpy as np

from app.motion.clustering import medoids
from app.motion.dtw import ssd_matrix
from app.motion.segmentation import segment
from bench.common import fmt_time, interleaved, matmul_gflops, median, print_table

D = 66
N_CONTENTS = 60


def make_contents(rng: np.random.Generator, n: int = N_CONTENTS, dims: int = D) -> list:
    """Smooth random curves (T_j, dims), T_j in 100..140, a few harmonics per column."""
    out = []
    for _ in range(n):
        T = int(rng.integers(100, 141))
        t = np.linspace(0.0, 1.0, T)[:, None]
        X = np.zeros((T, dims))
        for h in (1, 2, 3):
            amp = rng.normal(scale=0.6 / h, size=(1, dims))
            phase = rng.uniform(0, 2 * np.pi, size=(1, dims))
            X += amp * np.sin(2 * np.pi * h * t + phase)
        out.append(X + rng.normal(scale=0.3, size=(1, dims)))
    return out


def variant(rng: np.random.Generator, X: np.ndarray) -> np.ndarray:
    """A style variant: posture offset, amplitude change, per-frame noise."""
    mean = X.mean(axis=0)
    scale = rng.uniform(0.8, 1.2)
    offset = rng.normal(scale=0.08, size=(1, X.shape[1]))
    return mean + scale * (X - mean) + offset + rng.normal(scale=0.02, size=X.shape)


def warp(X: np.ndarray, factor: float) -> np.ndarray:
    n = max(2, int(round(len(X) * factor)))
    src = np.linspace(0.0, len(X) - 1.0, n)
    k = np.minimum(np.floor(src).astype(int), len(X) - 2)
    f = (src - k)[:, None]
    return (1 - f) * X[k] + f * X[k + 1]


def make_input(rng, contents, T: int):
    """Held-out variants, warped, concatenated to about T frames; (Y, truth)."""
    pieces, truth, start = [], [], 0
    while start < T:
        c = int(rng.integers(len(contents)))
        piece = warp(variant(rng, contents[c]), rng.uniform(0.7, 1.3))
        pieces.append(piece)
        truth.append((start, start + len(piece), c))
        start += len(piece)
    return np.concatenate(pieces), truth


def accuracy(seg, truth, content_of) -> float:
    found = {(s.input_start, s.input_end): content_of[s.fragment] for s in seg.snippets}
    ok = 0
    for a, b, c in truth:
        ok += any(
            abs(s - a) <= 2 and abs(e - b) <= 2 and cc == c for (s, e), cc in found.items()
        )
    return ok / len(truth)


def peak_memory(rng, T: int, n_frag: int) -> tuple[int, int, int]:
    frags = [rng.normal(size=(120, D)) for _ in range(n_frag)]
    Y = rng.normal(size=(T, D))
    segment(Y[:300], frags[:2])
    tracemalloc.start()
    # a fixed block height, so the block of local costs is O(ΣT_j) too (the default
    # block is capped at about 16 MB, which would hide the growth behind a constant)
    segment(Y, frags, block_rows=32)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return T, 120 * n_frag, peak


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench.bench_segmentation",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=3600, help="input frames T")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    contents = make_contents(rng)
    Y, truth = make_input(rng, contents, args.frames)
    T = len(Y)

    db60 = [variant(rng, X) for X in contents]
    db600 = [variant(rng, X) for X in contents for _ in range(10)]
    content600 = [c for c in range(N_CONTENTS) for _ in range(10)]
    # medoid of each content group (SSD within the group only)
    t0 = time.perf_counter()
    med = []
    for c in range(N_CONTENTS):
        members = [k for k, cc in enumerate(content600) if cc == c]
        S = ssd_matrix([db600[k] for k in members])
        med.append(members[int(medoids(S, np.zeros(len(members), dtype=np.int64))[0])])
    t_med = time.perf_counter() - t0

    cases = {
        "60 fragments": (db60, list(range(N_CONTENTS)), None, "float64"),
        "600 fragments": (db600, content600, None, "float64"),
        "600 fragments, float32": (db600, content600, None, "float32"),
        "600 fragments, 60 medoids": (db600, content600, med, "float64"),
    }
    results = {}

    def runner(name):
        frags, _, cand, precision = cases[name]

        def run():
            results[name] = segment(Y, frags, candidates=cand, precision=precision)

        return run

    samples = interleaved({name: runner(name) for name in cases}, repeats=args.repeats,
                          inner=1)
    rows = []
    for name, (frags, content_of, cand, _) in cases.items():
        S = sum(len(frags[k]) for k in (range(len(frags)) if cand is None else cand))
        t = median(samples[name])
        seg = results[name]
        rows.append([name, T, S, fmt_time(t), f"{T * S / t / 1e6:.0f}",
                     f"{accuracy(seg, truth, content_of):.1%}",
                     f"{len(seg.snippets)}/{len(truth)}"])
    print_table(
        ["database", "T", "ΣT_j", "time", "Mcells/s", "accuracy", "snippets"], rows,
        title=(f"segmentation, D = {D}, T = {T} input frames ({len(truth)} pieces), median "
               f"of {args.repeats} interleaved runs after a warm-up; machine matmul "
               f"{matmul_gflops():.0f} GFLOP/s"),
    )
    print(f"(medoids of the 600: within-group SSD matrices in {t_med:.1f} s, not included)")

    mem_rows = []
    for T_, n_frag in ((900, 60), (1800, 60), (3600, 60), (3600, 120), (3600, 240),
                       (7200, 240)):
        T_, S, peak = peak_memory(rng, T_, n_frag)
        mem_rows.append([T_, S, f"{peak / 1e6:.2f}", f"{peak / (T_ + S):.0f}",
                         f"{T_ * S * 8 / 1e6:.0f}"])
    print_table(
        ["T", "ΣT_j", "peak MB", "bytes/(T+ΣT_j)", "T x ΣT_j table MB"], mem_rows,
        title=("peak traced memory of one segment(block_rows=32) call (tracemalloc), "
               "fragments of 120 frames"),
    )
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
