"""Table 1 under two raters: can the learners show a non-linear gain when there is one?

Builds one Bandai DATASET folder (walk, bow, bye x 12 styles = 36 seed fragments, the first
120 frames of each ``_001`` clip; ``--blends`` space-time blends of random content-matched
pairs, alpha uniform in [-0.25, 1.25]) and labels it twice, with noise ``--noise``:

- ``simulated`` -- :class:`app.style.simulated.SimulatedAnnotator`, the project's rater
  (a smooth function of mean kinematic descriptors, nearly linear in alpha on blends);
- ``nonlinear`` -- :class:`app.style.simulated_nonlinear.NonlinearRater`, the benchmark
  rater with known non-linear perception (peak energy, tempo threshold, amplitude x timing
  interaction, jerk bursts, saturation).

For each rater it prints the linear R^2 of the noise-free ratings (linear interpolation of
the noise-free seed ratings against the noise-free blend ratings), writes labels.csv with
a test-retest repeat of ``--repeats`` blends (``repeat`` = 1 rows, an independent noise
draw), and runs the Table 1 protocol exactly as ``app.cli evaluate`` does (the CLI's
label-file noise floor, :func:`app.style.evaluation.evaluate_protocol`), printing the
report with the headroom table. It then checks the acceptance of issue 13 under the
non-linear rater: kernel ridge or SVR takes >= 40 % of the headroom with p < 0.01 on at
least two factors, and says plainly when it does not.

Run: ``.venv/bin/python -m bench.bench_table1 [--splits 200] [--jobs 2] [--out DIR]``.

Measured (2026-12-17, shared 2-core machine under load; defaults: 100 blends, noise 0.3,
40 test-retest repeats, 200 splits of 80 / 20, k = 3, seed 0; 1 min 47 s in all). Share =
share of the headroom above the noise floor, p = Wilcoxon over the 200 splits:

    rater  factor  R2 clean  floor  R2 labels  linear  krr (share, p)        svr (share, p)
    sim.   flow    0.906     0.085  0.643      0.231   0.186 (31 %, 1e-22)   0.225 (5 %, 4e-4)
    sim.   weight  0.971     0.125  0.852      0.233   0.200 (31 %, 2e-20)   0.248 (-14 %, worse)
    sim.   time    0.967     0.066  0.916      0.240   0.237 (2 %, n.s.)     0.240 (0 %, n.s.)
    nonl.  flow    0.369     0.067  0.335      2.775   2.660 (4 %, 1e-6)     2.689 (3 %, 6e-6)
    nonl.  weight  0.816     0.112  0.744      0.888   0.845 (6 %, 1e-5)     0.943 (-7 %, worse)
    nonl.  time    0.804     0.075  0.763      0.430   0.347 (23 %, 7e-25)   0.430 (0 %, p 0.02)

(sim. = simulated, nonl. = nonlinear; R2 clean = linear R^2 of the noise-free ratings,
R2 labels = the report's linear share on the noisy labels; linear, krr, svr = test MSE.
Linear ridge is worse than linear interpolation on every factor but Flow under the
simulated rater.) **The acceptance does not hold**: under the non-linear rater neither
kernel ridge nor SVR takes 40 % of the headroom with p < 0.01 on any factor; the best is
kernel ridge on Time, 23 %. On Flow and Weight, where the rater is the least linear, the
learners recover 4-6 %. A likely reason (not tested here): the non-linearity there (jerk
bursts and peak contrast of the time-warped blend) depends on how the two sources' frames
line up, which z (three PCA content coefficients per source, the sources' ratings and
alpha) barely describes, so a floor far below linear's MSE is not by itself learnable
headroom. The models were not changed or tuned for this rater.

That reason was then tested by giving the same models more blends to learn from
(2026-12-18, machine otherwise idle, the same code and seed; ``--blends 400 --splits 40
--test-size 50`` and ``--blends 800 --splits 40 --test-size 100``). The headroom is
learnable; it takes several hundred labelled blends:

    blends (train)  rater  factor  floor  linear  krr (share)   svr (share)
    400 (350)       nonl.  flow    0.101  2.383   1.712 (29 %)  1.809 (25 %)
                    nonl.  weight  0.074  0.742   0.538 (31 %)  0.540 (30 %)
                    nonl.  time    0.124  0.488   0.323 (45 %)  0.403 (23 %)
    800 (700)       nonl.  flow    0.102  2.039   1.329 (37 %)  1.494 (28 %)
                    nonl.  weight  0.094  0.561   0.321 (51 %)  0.418 (31 %)
                    nonl.  time    0.104  0.499   0.265 (59 %)  0.386 (28 %)
    800 (700)       sim.   flow    0.086  0.184   0.129 (56 %)  0.127 (58 %)
                    sim.   weight  0.105  0.242   0.145 (71 %)  0.171 (52 %)
                    sim.   time    0.083  0.202   0.152 (42 %)  0.154 (40 %)

Every kernel ridge and SVR share there has p < 1e-8 (Wilcoxon over 40 splits). So the
acceptance holds under the non-linear rater with 800 blends (kernel ridge on Weight and
Time), not with 400 (Time only) nor with the default 100. Linear ridge stays worse than
linear interpolation on Weight and Time at every size. 400 blends took 1 min 20 s in all,
800 blends 2 min 10 s.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from app.cli.style_cmds import _label_file_noise_floor
from app.folders import dataset as folder
from app.style import dataset as dsmod
from app.style.effort import motion_descriptors
from app.style.evaluation import evaluate_protocol, report_to_json, report_to_markdown
from app.style.headroom import linear_share
from app.style.simulated import SimulatedAnnotator, simulated_effort
from app.style.simulated_nonlinear import (
    NonlinearRater,
    motion_nonlinear_descriptors,
    nonlinear_effort,
)
from app.style.vocabulary import FACTORS
from bench.bench_style import BANDAI, build_bandai_dataset

CONTENTS = ("walk", "bow", "bye")
#: Acceptance (issue 13): share of the headroom, significance level, factors needed.
TARGET_SHARE = 0.40
TARGET_P = 0.01
TARGET_FACTORS = 2
RETEST = "\x00retest"


def _raters(noise: float, seed: int) -> dict:
    """name -> (rater, descriptor function, noise-free rating function, retest function)."""
    sim = SimulatedAnnotator(seed=seed, noise_std=noise)
    nl = NonlinearRater(seed=seed, noise_std=noise)
    return {
        "simulated": (
            sim, motion_descriptors, simulated_effort,
            lambda i, d: sim.rate_descriptors(i + RETEST, d),
        ),
        "nonlinear": (nl, motion_nonlinear_descriptors, nonlinear_effort, nl.retest),
    }  # fmt: skip


def label_with(ds, rater, describe, clean_fn, retest_fn, *, n_repeats: int, seed: int):
    """Write labels.csv for one rater; return the noise-free linear R^2 (3,) on the blends."""
    ids = ds.fragment_ids
    motions = {f: ds.fragments[f] for f in ids}
    motions.update({b.blend_id: ds.load_blend(b.blend_id) for b in ds.blends})
    desc = {k: describe(m) for k, m in motions.items()}
    rows = []
    for k, d in desc.items():
        f, w, t = rater.rate_descriptors(k, d)
        rows.append(dsmod.LabelRow(k, float(f), float(w), float(t), annotator=rater.name))
    rng = np.random.default_rng(seed + 17)
    blend_ids = [b.blend_id for b in ds.blends]
    for k in rng.choice(blend_ids, min(n_repeats, len(blend_ids)), replace=False):
        f, w, t = retest_fn(str(k), desc[str(k)])
        rows.append(
            dsmod.LabelRow(str(k), float(f), float(w), float(t), annotator=rater.name, repeat=True)
        )
    folder.write_labels(ds.root, rows)
    index = {f: n for n, f in enumerate(ids)}
    seed_clean = clean_fn(np.array([desc[f] for f in ids]))
    blend_clean = clean_fn(np.array([desc[b] for b in blend_ids]))
    pairs = np.array([[index[b.fragment_i], index[b.fragment_j]] for b in ds.blends])
    a = np.array([b.alpha for b in ds.blends])[:, None]
    lin = (1 - a) * seed_clean[pairs[:, 0]] + a * seed_clean[pairs[:, 1]]
    return linear_share(blend_clean, lin)


def acceptance(report: dict) -> tuple[bool, list[str]]:
    """Whether kernel ridge or SVR reaches the headroom target on enough factors."""
    lines, hits = [], 0
    for f in FACTORS:
        row = report["headroom"]["factors"][f]
        best = None
        for k in ("krr", "svr"):
            m = row["methods"].get(k)
            if m is None:
                continue
            ok = (
                m["headroom_share"] is not None
                and m["headroom_share"] >= TARGET_SHARE
                and m["p_value"] is not None
                and m["p_value"] < TARGET_P
                and m["gain"] > 0
            )
            share = "n/a" if m["headroom_share"] is None else f"{m['headroom_share']:.0%}"
            p = "n/a" if m["p_value"] is None else f"{m['p_value']:.2g}"
            text = f"{k} {share} (p {p})"
            if ok and best is None:
                best = text
            lines.append(f"  {f}: {text} -> {'meets' if ok else 'does not meet'} the target")
        hits += best is not None
    return hits >= TARGET_FACTORS, lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench.bench_table1", description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=BANDAI)
    parser.add_argument("--blends", type=int, default=100)
    parser.add_argument("--noise", type=float, default=0.3)
    parser.add_argument("--repeats", type=int, default=40, help="blends rated twice")
    parser.add_argument("--splits", type=int, default=200)
    parser.add_argument("--test-size", type=int, default=20)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--components", type=int, default=3)
    parser.add_argument("--out", type=Path, default=None, help="keep the dataset and reports")
    args = parser.parse_args(argv)
    if not args.data.is_dir():
        print(f"bench_table1: corpus not found at {args.data}", file=sys.stderr)
        return 2
    verdicts = {}
    with tempfile.TemporaryDirectory() as tmp:
        root = args.out or Path(tmp) / "dataset"
        t0 = time.perf_counter()
        ds = build_bandai_dataset(
            root, args.data, count=args.blends, seed=args.seed, contents=CONTENTS
        )
        print(f"dataset: {len(ds.fragments)} fragments ({' / '.join(CONTENTS)} x 12 styles, "
              f"<= 120 frames), {len(ds.blends)} blends, built in "
              f"{time.perf_counter() - t0:.1f} s; noise {args.noise}, {args.repeats} "
              f"test-retest repeats, {args.splits} splits")  # fmt: skip
        for name, (rater, describe, clean_fn, retest_fn) in _raters(args.noise, args.seed).items():
            r2 = label_with(
                ds, rater, describe, clean_fn, retest_fn, n_repeats=args.repeats, seed=args.seed
            )
            ds = folder.read_dataset(root)
            ta = dsmod.training_arrays(ds, n_components=args.components)
            floor, source = _label_file_noise_floor(ds, ta.label_ids)
            report = evaluate_protocol(
                ta.Z, ta.E, n_splits=args.splits, test_size=args.test_size, seed=args.seed,
                n_jobs=args.jobs, noise_floor=floor, noise_floor_source=source,
            )  # fmt: skip
            print()
            print(f"## rater: {name}")
            print(
                "linear R^2 of the noise-free ratings on the blends (flow / weight / time): "
                + " / ".join(f"{v:.3f}" for v in r2)
            )
            print(report_to_markdown(report), end="")
            print(f"({report['elapsed_s']:.0f} s)")
            ok, lines = acceptance(report)
            verdicts[name] = ok
            print(
                f"acceptance (krr or svr >= {TARGET_SHARE:.0%} of the headroom, p < {TARGET_P}, "
                f"on >= {TARGET_FACTORS} factors): " + ("MET" if ok else "NOT MET")
            )
            print("\n".join(lines))
            if args.out:
                (args.out / f"report_{name}.json").write_text(report_to_json(report))
                (args.out / f"linear_r2_{name}.json").write_text(json.dumps(r2.tolist()))
    print()
    if verdicts.get("nonlinear"):
        print("Under the non-linear rater the acceptance holds.")
    else:
        print(
            "Under the non-linear rater the acceptance does NOT hold: kernel ridge and SVR do "
            f"not take {TARGET_SHARE:.0%} of the headroom with p < {TARGET_P} on "
            f"{TARGET_FACTORS} factors."
        )
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
