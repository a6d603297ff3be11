"""Phase and foot skating of walk blends: whole takes against their strides (`app.motion.gait`).

For each walk pair of ``bench_blends.WALK_PAIRS`` at alpha 0.5: the whole takes blended, and
the k-th middle stride (left heel strike to left heel strike, not the first or the last) of
one take blended with the k-th of the other. **Opposite feet** is the share of blend frames
whose two seed frames (the space-time warp's times) lead with different feet, counting only
frames where both seeds' ankles are more than 5 cm apart along the walking direction.
**Skating** is ``quality_report``'s foot skating of the blend over that of the worse seed.

Measured: whole takes 21.8 % of frames on opposite feet (23.7 % over the 9 pairs whose step
counts differ, 4.9 % for the one pair that agrees), skating ratio 1.11; 29 stride pairs
3.5 % (max 12.9 %), skating ratio 0.98.

Run: ``.venv/bin/python -m bench.bench_gait [--data DIR]`` (about ten seconds).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from app.motion import bvh, gait, pose, quality
from app.motion.charts import joint_charts, to_chart
from app.motion.dtw import ssd_path
from app.motion.ik import find_leg_chains
from app.motion.interpolation import blend_motions
from app.motion.kinematics import forward_kinematics
from app.motion.skeleton import Motion
from app.motion.time_warp import space_time_warp
from bench.bench_blends import BANDAI, WALK_PAIRS
from bench.common import print_table

ALPHA = 0.5
CLEAR_CM = 5.0
DIRECTION_HALF_WINDOW = 8  # frames either side for the walking direction


def lead(m: Motion) -> np.ndarray:
    """(F,) left ankle minus right ankle along the walking direction (cm): > 0 left ahead."""
    p = forward_kinematics(m)
    legs = {leg.side: leg.ankle for leg in find_leg_chains(m.skeleton)}
    root = p[:, pose.body_root(m.skeleton)][:, [0, 2]]
    idx = np.arange(len(root))
    d = (root[np.minimum(idx + DIRECTION_HALF_WINDOW, len(root) - 1)]
         - root[np.maximum(idx - DIRECTION_HALF_WINDOW, 0)])  # fmt: skip
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
    return ((p[:, legs["L"]] - p[:, legs["R"]])[:, [0, 2]] * d).sum(axis=1)


def measure(mi: Motion, mj: Motion) -> tuple[float, float]:
    """(share of frames on opposite feet, blend skating / worse seed's skating)."""
    Pi, Pj = pose.encode(mi), pose.encode(mj)
    charts = joint_charts([Pi, Pj])
    _, w = ssd_path(
        pose.content_features(to_chart(Pi, charts)), pose.content_features(to_chart(Pj, charts))
    )
    si, sj = space_time_warp(w, ALPHA)
    a, b = lead(mi)[np.rint(si).astype(int)], lead(mj)[np.rint(sj).astype(int)]
    clear = (np.abs(a) > CLEAR_CM) & (np.abs(b) > CLEAR_CM)
    opposite = float(np.mean(np.sign(a[clear]) != np.sign(b[clear]))) if clear.any() else 0.0
    skate = quality.quality_report(blend_motions(mi, mj, ALPHA, path=w))["foot_skating"]
    worse = max(quality.quality_report(m)["foot_skating"] for m in (mi, mj))
    return opposite, skate / worse


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench.bench_gait", description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=BANDAI)
    args = parser.parse_args(argv)
    if not args.data.is_dir():
        print(f"bench_gait: corpus not found at {args.data}", file=sys.stderr)
        return 2
    rows, whole, strides, differ = [], [], [], []
    for a, b in WALK_PAIRS:
        mi, mj = (bvh.parse((args.data / f"dataset-1_walk_{n}.bvh").read_text()) for n in (a, b))
        steps = [sum(len(s) for s in gait.gait_events(m).strikes.values()) for m in (mi, mj)]
        whole.append(measure(mi, mj))
        differ.append(steps[0] != steps[1])
        ci, cj = gait.find_gait_cycles(mi, foot="left"), gait.find_gait_cycles(mj, foot="left")
        pairs = [measure(mi.slice(x.start, x.end), mj.slice(y.start, y.end))
                 for x, y in list(zip(ci, cj, strict=False))[1:min(len(ci), len(cj)) - 1]]
        strides += pairs
        rows.append([f"{a} + {b}", f"{steps[0]} / {steps[1]}", f"{100 * whole[-1][0]:.1f}",
                     f"{whole[-1][1]:.2f}", len(pairs),
                     f"{100 * np.mean([p[0] for p in pairs]):.1f}" if pairs else "-",
                     f"{np.mean([p[1] for p in pairs]):.2f}" if pairs else "-"])
    print_table(["walk pair", "steps", "whole opp %", "whole skate", "strides", "stride opp %",
                 "stride skate"], rows, title=f"walk blends at alpha {ALPHA}")
    W, S, D = np.array(whole), np.array(strides), np.array(differ)
    print(f"whole takes: opposite feet {100 * W[:, 0].mean():.1f} % "
          f"({100 * W[D, 0].mean():.1f} % over {D.sum()} pairs with different step counts), "
          f"skating ratio {W[:, 1].mean():.2f}")
    print(f"strides: {len(S)} pairs, opposite feet {100 * S[:, 0].mean():.1f} % "
          f"(max {100 * S[:, 0].max():.1f} %), skating ratio {S[:, 1].mean():.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
