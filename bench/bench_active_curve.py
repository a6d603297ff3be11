"""Active vs random choice of the blends to label: kernel ridge learning curves on Bandai.

Seed fragments: walk, bow, bye x 12 styles of the Bandai Namco corpus (the first 120 frames
of each ``_001`` clip, read in place from ``--data``). ``--blends`` space-time blends of
random content-matched pairs (alpha uniform in [-0.25, 1.25]) are generated once, in
memory, and described once for each rater:

- ``simulated`` -- :class:`app.style.simulated.SimulatedAnnotator` (nearly linear in alpha);
- ``nonlinear`` -- :class:`app.style.simulated_nonlinear.NonlinearRater` (known non-linear
  perception).

For every rater and every seed ``s`` (``--seeds``): the rater's noise is seeded by ``s``
(std ``--noise``; the seed fragments are rated too, since z carries their ratings), and the
blends are shuffled by ``s`` into a held-out test set (``--test``) and a candidate pool
(``--pool``). Both strategies start from the same ``budgets[0]`` random pool rows and add
``--step`` rows at a time (:func:`app.style.active.learning_curve`): *active* takes the
rows the information criterion ``--criterion`` of the current kernel ridge model ranks first
(greedy, conditioned on each pick; :data:`app.style.active.CRITERIA`), *random* takes
random rows. Kernel ridge with 10-fold tuning is
refitted at every step and scored on the test set against its (noisy) ratings.

The table gives, per rater and budget, the mean test MSE (mean of the three factors) over
seeds of each strategy, the mean paired difference active - random with the share of seeds
where active was better, and the two-sided Wilcoxon signed-rank p-value over the seeds.
The noise floor is the measured mean squared rating noise on the test sets (what a perfect
model would still score). It also prints how many labels active choice needs to reach
random choice's MSE at the largest budget (linear interpolation on the mean curve; issue 13
asks for <= 60 against random's 100). ``--out DIR`` writes the curves as JSON and a PNG.

Run: ``.venv/bin/python -m bench.bench_active_curve [--seeds 20] [--quick] [--out DIR]``.

Measured (2026-12-18, shared 2-core machine under load, 20 seeds, 400 blends, pool 240,
test 150, noise 0.3, start 10, step 5; 5 min 36 s in all), criterion ``variance`` (the
largest posterior variance). Test MSE, mean of the three factors and of the 20 seeds;
d = active - random; p = Wilcoxon over the seeds:

    labels   simulated: active  random  d       p        nonlinear: active  random  d       p
    10                  0.556   0.556   0       -                   1.939   1.939   0       -
    20                  0.239   0.300  -0.061   3e-5                1.173   1.338  -0.165   1e-4
    30                  0.222   0.253  -0.031   1e-5                1.134   1.204  -0.071   0.02
    40                  0.214   0.236  -0.022   0.01                1.077   1.169  -0.091   0.002
    60                  0.205   0.217  -0.013   0.005               1.011   1.034  -0.022   0.18
    80                  0.196   0.205  -0.009   0.009               0.969   1.029  -0.060   9e-4
    100                 0.194   0.196  -0.002   0.37                0.967   0.986  -0.019   0.10
    noise floor         0.089                                       0.083

Active choice is better than random at every budget from 20 to 80 under the simulated
rater (Wilcoxon p < 0.05 at each of these budgets over the 20 paired seeds, not corrected
for testing six budgets) and at 20, 30, 40 and 80 under the non-linear one; the gain is
largest at 20 labels (20 % / 12 % lower MSE) and not significant at 100. It does **not**
meet issue 13's acceptance: active choice needs about 83 (simulated) and 72 (non-linear)
labels to reach random choice's MSE at 100, not <= 60. Under the non-linear rater both
curves stay far above the noise floor (0.97 against 0.08 at 100 labels; Flow alone 1.76),
as in the Table 1 bench. The floors are below 0.3^2 = 0.09 because ratings are clipped to [-3, 3].

The other criteria, same day, same settings and seeds (labels active choice needs to reach
random choice's MSE at 100 labels, simulated / non-linear rater; MSE at 100 labels active
vs random):

    criterion             simulated          nonlinear
    variance              83 (0.194/0.196)   72 (0.967/0.986)
    variance_reduction    83 (0.191/0.196)   93 (0.973/0.986)
    density_variance      91 (0.194/0.196)   82 (0.959/0.986)

None reaches <= 60 here, and the differences between criteria are within the noise of
the figure: the two curves are nearly flat from 60 labels on (random 0.217 -> 0.196 and
1.034 -> 0.986), so where the active curve crosses random's 100-label level moves by tens of
labels with a 0.005 change of the mean. Part of the error no choice of blends removes: z
carries the seeds' own noisy ratings (one rating each here), so even the noise-free target
is predicted from noisy inputs. ``bench_active_service`` measures the same comparison
through the service, where three experts rate each seed.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from app.motion import bvh
from app.motion.interpolation import blend_motions
from app.style.active import CRITERIA, DEFAULT_CRITERION, learning_curve
from app.style.dataset import content_sequences
from app.style.effort import motion_descriptors
from app.style.features import build_z, fit_content_basis
from app.style.simulated import SimulatedAnnotator, simulated_effort
from app.style.simulated_nonlinear import (
    NonlinearRater,
    motion_nonlinear_descriptors,
    nonlinear_effort,
)
from bench.bench_style import BANDAI, STYLES
from bench.common import print_table

CONTENTS = ("walk", "bow", "bye")
BUDGETS = (10, 20, 30, 40, 60, 80, 100)
QUICK_BUDGETS = (10, 20, 30)
MIN_FRAMES = 8
#: name -> (rater class, descriptor function of a Motion, noise-free rating of descriptors)
RATERS = {
    "simulated": (SimulatedAnnotator, motion_descriptors, simulated_effort),
    "nonlinear": (NonlinearRater, motion_nonlinear_descriptors, nonlinear_effort),
}


def load_fragments(data_dir: Path, contents=CONTENTS, max_frames: int = 120):
    """Seed fragments read in place: ids, motions, content group per fragment."""
    ids, motions, groups = [], [], []
    for c, content in enumerate(contents):
        for style in STYLES:
            m = bvh.parse((data_dir / f"dataset-1_{content}_{style}_001.bvh").read_text())
            ids.append(f"{content}_{style}")
            motions.append(m.slice(0, min(m.n_frames, max_frames)))
            groups.append(c)
    return ids, motions, np.array(groups)


def make_blends(motions, groups, count: int, seed: int):
    """``count`` blends of random same-content pairs: pairs (n, 2), alpha (n,), motions."""
    cand = np.array(
        [(i, j) for i in range(len(motions)) for j in range(len(motions))
         if i != j and groups[i] == groups[j]]
    )  # fmt: skip
    rng = np.random.default_rng(seed)
    pairs, alphas, out = [], [], []
    while len(out) < count:
        i, j = cand[rng.integers(len(cand))]
        a = float(rng.uniform(-0.25, 1.25))
        m = blend_motions(motions[i], motions[j], a)
        if m.n_frames < MIN_FRAMES:
            continue
        pairs.append((i, j))
        alphas.append(a)
        out.append(m)
    return np.array(pairs, dtype=np.int64), np.array(alphas), out


def rate(name: str, seed: int, noise: float, D_seed, D_blend, seed_ids, blend_ids):
    """Noisy ratings of seeds and blends, and the noise-free blend ratings, for one seed."""
    cls, _, clean_fn = RATERS[name]
    rater = cls(seed=seed, noise_std=noise)
    E_seed = np.array([rater.rate_descriptors(k, d) for k, d in zip(seed_ids, D_seed, strict=True)])
    E = np.array([rater.rate_descriptors(k, d) for k, d in zip(blend_ids, D_blend, strict=True)])
    return E_seed, E, clean_fn(D_blend)


def wilcoxon_p(d) -> float | None:
    """Two-sided Wilcoxon signed-rank p-value of paired differences; None if all are zero."""
    from scipy.stats import wilcoxon

    d = np.asarray(d, dtype=np.float64)
    if len(d) < 2 or np.allclose(d, 0.0):
        return None
    return float(wilcoxon(d, alternative="two-sided", zero_method="wilcox").pvalue)


def labels_to_reach(n_labels, mse, target: float) -> float | None:
    """Labels at which a mean curve first reaches ``target`` (linear interpolation), or None."""
    n, m = np.asarray(n_labels, dtype=float), np.asarray(mse, dtype=float)
    hit = np.flatnonzero(m <= target)
    if not len(hit):
        return None
    k = int(hit[0])
    if k == 0:
        return float(n[0])
    return float(n[k - 1] + (n[k] - n[k - 1]) * (m[k - 1] - target) / (m[k - 1] - m[k]))


def run(args) -> dict:
    """Every curve: ``{rater: {"active": (S, B), "random": (S, B), "floor": (S,), ...}}``."""
    budgets = tuple(args.budgets)
    t0 = time.perf_counter()
    ids, motions, groups = load_fragments(args.data)
    seqs = content_sequences(motions)
    C = fit_content_basis(seqs, 3, 32).transform(seqs)
    pairs, alpha, blends = make_blends(motions, groups, args.blends, args.blend_seed)
    blend_ids = [f"blend{k:04d}" for k in range(len(blends))]
    desc = {
        name: (np.array([fn(m) for m in motions]), np.array([fn(m) for m in blends]))
        for name, (_, fn, _) in RATERS.items()
    }
    print(f"{len(motions)} seed fragments ({' / '.join(CONTENTS)} x {len(STYLES)} styles, <= 120 "
          f"frames), {len(blends)} blends, described for {len(RATERS)} raters in "
          f"{time.perf_counter() - t0:.1f} s; per seed: pool {args.pool}, test {args.test}, "
          f"noise std {args.noise}, start {budgets[0]} random, step {args.step}", flush=True)
    out = {}
    for name in RATERS:
        t1 = time.perf_counter()
        act, rnd, floor, per_factor = [], [], [], {"active": [], "random": []}
        for s in range(args.seeds):
            E_seed, E, clean = rate(name, s, args.noise, *desc[name], ids, blend_ids)
            Z = build_z(C, E_seed, pairs, alpha)
            order = np.random.default_rng([s, 101]).permutation(len(Z))
            test, pool = order[: args.test], order[args.test : args.test + args.pool]
            floor.append(float(((E[test] - clean[test]) ** 2).mean()))
            for strategy, sink in (("active", act), ("random", rnd)):
                c = learning_curve(
                    Z[pool], E[pool], Z[test], E[test], strategy=strategy,
                    n_initial=budgets[0], step=args.step, n_max=budgets[-1], seed=s,
                    criterion=args.criterion,
                )  # fmt: skip
                at = [c["n_labels"].index(b) for b in budgets]
                sink.append([c["mse"][k] for k in at])
                per_factor[strategy].append([c["mse_per_factor"][k] for k in at])
        out[name] = {
            "budgets": list(budgets),
            "active": np.array(act),
            "random": np.array(rnd),
            "floor": np.array(floor),
            "active_per_factor": np.array(per_factor["active"]),
            "random_per_factor": np.array(per_factor["random"]),
            "elapsed_s": time.perf_counter() - t1,
        }
        print(f"{name}: {args.seeds} seeds x 2 strategies in {out[name]['elapsed_s']:.1f} s",
              flush=True)  # fmt: skip
    return out


def report(results: dict, seeds: int) -> None:
    for name, r in results.items():
        A, R = r["active"], r["random"]
        rows = []
        for k, b in enumerate(r["budgets"]):
            d = A[:, k] - R[:, k]
            p = wilcoxon_p(d)
            rows.append([
                b, f"{A[:, k].mean():.3f}", f"{R[:, k].mean():.3f}", f"{d.mean():+.3f}",
                f"{(d < 0).sum()}/{len(d)}",
                "same start" if p is None else f"{p:.3g}",
                f"{r['floor'].mean():.3f}",
            ])  # fmt: skip
        print_table(
            ["labels", "active MSE", "random MSE", "active - random", "active better",
             "Wilcoxon p", "noise floor"],
            rows,
            title=f"rater {name}: kernel ridge test MSE (mean of 3 factors, mean over {seeds} "
            "seeds)",
        )  # fmt: skip
        n = r["budgets"]
        target = R[:, -1].mean()
        need = labels_to_reach(n, A.mean(0), target)
        print(
            f"  random choice reaches {target:.3f} with {n[-1]} labels; active choice reaches it "
            + ("within the budgets: never" if need is None else f"with {need:.0f} labels")
            + "\n  per factor at the largest budget (flow / weight / time): active "
            + " / ".join(f"{v:.3f}" for v in r["active_per_factor"][:, -1].mean(0))
            + ", random "
            + " / ".join(f"{v:.3f}" for v in r["random_per_factor"][:, -1].mean(0))
        )
        print()


def write_outputs(results: dict, out: Path) -> None:
    """curves.json and learning_curves.png (mean curves, +-1 standard error over seeds)."""
    out.mkdir(parents=True, exist_ok=True)
    blob = {
        name: {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in r.items()}
        for name, r in results.items()
    }
    (out / "curves.json").write_text(json.dumps(blob, indent=1))
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(5 * len(results), 3.8), squeeze=False)
    for ax, (name, r) in zip(axes[0], results.items(), strict=True):
        for key, colour in (("active", "#3b7dd8"), ("random", "#e07b39")):
            M = r[key]
            se = M.std(0, ddof=1) / np.sqrt(len(M)) if len(M) > 1 else np.zeros(M.shape[1])
            ax.errorbar(r["budgets"], M.mean(0), yerr=se, label=key, color=colour, capsize=3)
        ax.axhline(r["floor"].mean(), color="#777", ls="--", label="noise floor")
        ax.set(title=f"rater: {name}", xlabel="labelled blends", ylabel="test MSE")
        ax.legend()
    fig.tight_layout()
    fig.savefig(out / "learning_curves.png", dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="bench.bench_active_curve", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--data", type=Path, default=BANDAI)
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--blends", type=int, default=400, help="blends generated once")
    parser.add_argument("--pool", type=int, default=240, help="candidate pool per seed")
    parser.add_argument("--test", type=int, default=150, help="held-out test blends per seed")
    parser.add_argument("--budgets", type=int, nargs="+", default=list(BUDGETS))
    parser.add_argument("--step", type=int, default=5, help="labels added per refit")
    parser.add_argument("--noise", type=float, default=0.3)
    parser.add_argument("--criterion", choices=CRITERIA, default=DEFAULT_CRITERION,
                        help="information criterion of active choice")
    parser.add_argument("--blend-seed", type=int, default=0)
    parser.add_argument("--quick", action="store_true",
                        help="2 seeds, 120 blends, budgets 10 20 30 (a smoke run)")  # fmt: skip
    parser.add_argument("--out", type=Path, default=None, help="write curves.json and a PNG")
    args = parser.parse_args(argv)
    if args.quick:
        args.seeds, args.blends, args.pool, args.test = 2, 120, 60, 50
        args.budgets = list(QUICK_BUDGETS)
    if not args.data.is_dir():
        print(f"bench_active_curve: corpus not found at {args.data}", file=sys.stderr)
        return 2
    budgets = sorted(set(args.budgets))
    if budgets[0] < 2 or any((b - budgets[0]) % args.step for b in budgets):
        parser.error(f"budgets must be >= 2 and {budgets[0]} + a multiple of --step {args.step}")
    if args.pool < budgets[-1] or args.test + args.pool > args.blends:
        parser.error("need pool >= the largest budget and pool + test <= blends")
    args.budgets = budgets
    t0 = time.perf_counter()
    results = run(args)
    print()
    report(results, args.seeds)
    if args.out:
        write_outputs(results, args.out)
        print(f"curves and plot written to {args.out}")
    print(f"total {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
