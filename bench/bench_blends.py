"""Smoothness of space-time blends against their seeds (`app.motion.interpolation`, sec. 5).

Real takes from the Bandai Namco corpus, whole clips, blended with ``blend_motions``.
Roughness is the **p95 jerk**: the 95th percentile over frames of the mean over joints of
the third difference of world joint positions times fps^3 (file units, cm/s^3;
:func:`app.motion.quality.frame_jerk`). A blend inside alpha in [0, 1] should not be
rougher than its rougher seed.

Tables:

1. walk pairs across styles (both take ids) at alpha 0.25, 0.5, 0.75: p95 jerk of the
   blend and of each seed, the ratio to the rougher seed, and the longest run the DTW
   path holds one take on a frame while the other moves on (frames; long runs are where
   the takes' numbers of steps differ);
2. the share of blends flagged by the quality gate (``quality.compare_to_seeds``, as used
   when blends are generated) on the corpus walk, bow, bye x 12 styles (``_001`` takes,
   whole), every same-action pair once with alpha drawn uniformly in [0, 1] (seeded);
   target under 10 %.

Measured (whole takes; table 2 covers 198 pairs, 66 per action):

* before the fitted warp curve (blends played the DTW staircase directly, run midpoints):
  table 1 ratio to the rougher seed median 3.79, max 8.70, 28 of 30 above 1.25 (largest
  at alpha 0.25 for the faster seed first: normal_001 + sad_002 179,304 against 20,600
  and 9,146); gate 73 of 198 flagged (36.9 %: walk 47 of 66, bow 15, bye 11), on jerk
  59, max_joint_speed 27, jitter 26, speed_outlier_fraction 18, foot_skating 7.
* after: table 1 median 0.58, max 0.97, none above 1.25; gate 7 of 198 (3.5 %: walk 1,
  bow 6, bye 0), all on foot_skating. The six bows skate as much with the old warp
  (4-5.5 cm/s against seeds of at most 0.9): both seeds stand still, and averaging joint
  angles of two stances moves the feet; the warp does not cause it. Single gate blends
  still reach p95 ratios of 1.8 (walk), 1.9 (bow) and 3.7 (bye) without being flagged
  (before: 9.9, 6.9, 5.6).

Run: ``.venv/bin/python -m bench.bench_blends [--quick] [--data DIR] [--seed 0]``
(about three minutes; ``--quick`` runs table 1 only).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

from app.motion import bvh, pose, quality
from app.motion.charts import joint_charts, to_chart
from app.motion.dtw import ssd_path
from app.motion.interpolation import blend_motions
from app.motion.kinematics import forward_kinematics
from bench.common import print_table

REPO = Path(__file__).resolve().parent.parent
BANDAI = REPO.parent / "shared" / "data" / "bandai-namco-1" / "data"
WALK_PAIRS = (
    ("normal_001", "sad_002"),
    ("happy_001", "sad_001"),
    ("happy_002", "sad_002"),
    ("angry_001", "old_001"),
    ("angry_002", "old_002"),
    ("normal_001", "proud_001"),
    ("proud_002", "tired_002"),
    ("not-confident_001", "active_001"),
    ("feminine_002", "childish_002"),
    ("masculinity_001", "tired_001"),
)
ALPHAS = (0.25, 0.5, 0.75)
GATE_ACTIONS = ("walk", "bow", "bye")
GATE_STYLES = (
    "normal", "happy", "sad", "angry", "proud", "not-confident",
    "masculinity", "feminine", "childish", "old", "tired", "active",
)  # fmt: skip
RATIO_LIMIT = 1.25


def p95_jerk(motion) -> float:
    """95th percentile over frames of the mean joint jerk (units/s^3)."""
    return float(np.percentile(quality.frame_jerk(forward_kinematics(motion), motion.fps), 95))


def longest_hold(mi, mj) -> int:
    """Longest run of the blend's DTW path that holds one take on one frame."""
    Pi, Pj = pose.encode(mi), pose.encode(mj)
    charts = joint_charts([Pi, Pj])
    _, w = ssd_path(
        pose.content_features(to_chart(Pi, charts)), pose.content_features(to_chart(Pj, charts))
    )
    best = 0
    for col in (0, 1):
        still = np.diff(w[:, col]) == 0
        run = 0
        for s in still:
            run = run + 1 if s else 0
            best = max(best, run)
    return best


def walk_table(data: Path) -> tuple[list[list[str]], list[float]]:
    rows, ratios = [], []
    for a, b in WALK_PAIRS:
        mi = bvh.parse((data / f"dataset-1_walk_{a}.bvh").read_text())
        mj = bvh.parse((data / f"dataset-1_walk_{b}.bvh").read_text())
        ji, jj = p95_jerk(mi), p95_jerk(mj)
        hold = longest_hold(mi, mj)
        for alpha in ALPHAS:
            m = blend_motions(mi, mj, alpha)
            jb = p95_jerk(m)
            ratio = jb / max(ji, jj)
            ratios.append(ratio)
            rows.append([
                f"{a} + {b}", f"{alpha:g}", f"{mi.n_frames}/{mj.n_frames}->{m.n_frames}",
                f"{jb:,.0f}", f"{ji:,.0f}", f"{jj:,.0f}", f"{ratio:.2f}", str(hold),
            ])  # fmt: skip
    return rows, ratios


def gate_share(data: Path, seed: int) -> tuple[list[list[str]], Counter, int, int]:
    rng = np.random.default_rng(seed)
    rows, reasons = [], Counter()
    n_all = n_flagged = 0
    for action in GATE_ACTIONS:
        takes = {}
        for style in GATE_STYLES:
            path = data / f"dataset-1_{action}_{style}_001.bvh"
            if path.is_file():
                m = bvh.parse(path.read_text())
                takes[style] = (m, quality.quality_report(m))
        names = sorted(takes)
        n = flagged = 0
        ratios = []
        for x in range(len(names)):
            for y in range(x + 1, len(names)):
                (mi, qi), (mj, qj) = takes[names[x]], takes[names[y]]
                alpha = float(rng.uniform(0.0, 1.0))
                m = blend_motions(mi, mj, alpha)
                report = quality.quality_report(m)
                bad, why = quality.compare_to_seeds(report, [qi, qj])
                ratios.append(p95_jerk(m) / max(p95_jerk(mi), p95_jerk(mj)))
                n += 1
                if bad:
                    flagged += 1
                    reasons.update(r.split(" ")[0] for r in why)
        rows.append([action, str(len(names)), str(n), str(flagged), f"{100 * flagged / n:.0f} %",
                     f"{np.median(ratios):.2f}", f"{np.max(ratios):.2f}"])  # fmt: skip
        n_all += n
        n_flagged += flagged
    return rows, reasons, n_all, n_flagged


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench.bench_blends", description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=BANDAI)
    parser.add_argument("--seed", type=int, default=0, help="seed of the gate's alphas")
    parser.add_argument("--quick", action="store_true", help="walk table only")
    args = parser.parse_args(argv)
    if not args.data.is_dir():
        print(f"bench_blends: corpus not found at {args.data}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    rows, ratios = walk_table(args.data)
    print_table(
        ["walk pair", "alpha", "frames", "p95 blend", "p95 i", "p95 j", "/ rougher", "hold"],
        rows,
        title="p95 jerk (cm/s^3) of walk blends against their seeds",
    )
    over = sum(r > RATIO_LIMIT for r in ratios)
    took = time.perf_counter() - t0
    print(f"ratio to the rougher seed: median {np.median(ratios):.2f}, max {max(ratios):.2f}; "
          f"{over} of {len(ratios)} above {RATIO_LIMIT} ({took:.1f} s)\n")  # fmt: skip
    if args.quick:
        return 0
    t0 = time.perf_counter()
    rows, reasons, n, flagged = gate_share(args.data, args.seed)
    print_table(
        ["action", "takes", "blends", "flagged", "share", "p95 ratio med", "p95 ratio max"],
        rows,
        title="quality gate on same-action blends, alpha uniform in [0, 1]",
    )
    share = 100 * flagged / n
    print(f"flagged {flagged} of {n} ({share:.1f} %, target < 10 %): "
          f"{'ok' if share < 10 else 'MISSED'}; by metric: {dict(reasons.most_common())} "
          f"({time.perf_counter() - t0:.1f} s)")  # fmt: skip
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
