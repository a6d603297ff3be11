"""Style-learning benchmark on real motion capture (paper sec. 8, Table 1).

Builds a DATASET folder from the Bandai Namco corpus — five contents x twelve styles = 60
seed fragments (the first ``--max-frames`` frames of each ``_001`` clip), 105 space-time
blends of random content-matched pairs with alpha uniform in [-0.25, 1.25] — labels every
item with the simulated annotator (:mod:`app.style.simulated`, a deterministic kinematic
function plus seeded noise standing in for the LMA expert), then runs the Table 1
protocol for the four models and times it, and times one retrain with 10-fold tuning.

Run: ``.venv/bin/python -m bench.bench_style [--splits 500] [--jobs 2] [--out DIR]``.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from app.folders import dataset as folder
from app.style import dataset as dsmod
from app.style.active import learning_curve
from app.style.evaluation import evaluate_protocol, report_to_json, report_to_markdown
from app.style.models import make_model
from app.style.simulated import SimulatedAnnotator, label_items
from app.style.vocabulary import MODEL_KINDS
from bench.common import fmt_time, interleaved, median, print_table

REPO = Path(__file__).resolve().parent.parent
BANDAI = REPO.parent / "shared" / "data" / "bandai-namco-1" / "data"
CONTENTS = ("walk", "run", "bow", "bye", "guide")
STYLES = (
    "normal", "happy", "sad", "angry", "proud", "not-confident",
    "masculinity", "feminine", "childish", "old", "tired", "active",
)  # fmt: skip

log = logging.getLogger("bench.style")


def build_bandai_dataset(
    root: Path,
    data_dir: Path = BANDAI,
    *,
    count: int = 105,
    max_frames: int = 120,
    seed: int = 0,
    annotator: SimulatedAnnotator | None = None,
    contents: tuple[str, ...] = CONTENTS,
) -> folder.FolderDataset:
    """Write the DATASET folder (``contents`` x 12 styles, 60 fragments by default, and
    ``count`` blends), labelled by the annotator."""
    from app.motion import bvh

    annotator = annotator or SimulatedAnnotator(seed=seed)
    root = Path(root)
    clusters = []
    for c, content in enumerate(contents):
        for style in STYLES:
            path = data_dir / f"dataset-1_{content}_{style}_001.bvh"
            m = bvh.parse(path.read_text())
            m = m.slice(0, min(m.n_frames, max_frames))
            folder.write_fragment(root, f"{content}_{style}", m)
            clusters.append(c)
    ds = folder.read_dataset(root)
    # fragment ids sort by content first, so the cluster list must follow that order
    by_id = {f"{c}_{s}": k for k, c in enumerate(contents) for s in STYLES}
    cl = np.array([by_id[f] for f in ds.fragment_ids])
    folder.generate_blends(ds, count, alpha_min=-0.25, alpha_max=1.25, seed=seed, clusters=cl)
    labels = label_items(annotator, ds.fragments)
    labels += label_items(annotator, {b.blend_id: ds.load_blend(b.blend_id) for b in ds.blends})
    folder.write_labels(root, labels)
    return folder.read_dataset(root)


def time_retrain(Z, E, kinds=MODEL_KINDS, repeats: int = 3) -> dict:
    """Median wall time (s) of one fit with 10-fold tuning, per kind (interleaved)."""
    samples = interleaved(
        {k: (lambda k=k: make_model(k).fit(Z, E)) for k in kinds}, repeats=repeats, warmup=1
    )
    return {k: median(v) for k, v in samples.items()}


def active_vs_random(ds, test_arrays, *, pool_size=200, seed=0, n_max=100, step=10, runs=5):
    """Test MSE of kernel ridge against the number of labels: active vs random choice.

    A pool of ``pool_size`` extra blends (new random pairs and alphas) is generated and
    labelled by the same simulated annotator; labels are drawn from it, and the model is
    scored on the 105 benchmark blends. Averaged over ``runs`` random initial sets.
    """
    pool_ds = folder.read_dataset(ds.root)
    by_id = {f"{c}_{s}": k for k, c in enumerate(CONTENTS) for s in STYLES}
    cl = np.array([by_id[f] for f in pool_ds.fragment_ids])
    rows = folder.generate_blends(pool_ds, pool_size, seed=seed + 1000, clusters=cl, prefix="pool")
    ann = SimulatedAnnotator(seed=seed)
    labels = list(pool_ds.labels) + label_items(
        ann, {r.blend_id: pool_ds.load_blend(r.blend_id) for r in rows}
    )
    folder.write_labels(ds.root, labels)
    full = dsmod.training_arrays(folder.read_dataset(ds.root), n_components=test_arrays.C.shape[1])
    is_pool = np.array([i.startswith("pool") for i in full.label_ids])
    curves = {}
    for strategy in ("active", "random"):
        mse = []
        for r in range(runs):
            c = learning_curve(
                full.Z[is_pool], full.E[is_pool], full.Z[~is_pool], full.E[~is_pool],
                strategy=strategy, n_initial=step, step=step, n_max=n_max, seed=seed + r,
            )  # fmt: skip
            mse.append(c["mse"])
        curves[strategy] = {"n_labels": c["n_labels"], "mse": np.mean(mse, 0).tolist()}
    return curves


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench.bench_style", description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=BANDAI)
    parser.add_argument("--splits", type=int, default=500)
    parser.add_argument("--test-size", type=int, default=20)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--components", type=int, default=3)
    parser.add_argument("--max-frames", type=int, default=120)
    parser.add_argument("--out", type=Path, default=None, help="keep the dataset and report here")
    parser.add_argument(
        "--compare", type=int, default=0, metavar="SPLITS",
        help="also compare the endpoint and prior options on SPLITS splits",
    )  # fmt: skip
    parser.add_argument(
        "--active", action="store_true", help="also run the active-vs-random learning curves"
    )
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(name)s %(message)s")
    if not args.data.is_dir():
        print(f"bench_style: corpus not found at {args.data}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        root = args.out or Path(tmp) / "dataset"
        t0 = time.perf_counter()
        ds = build_bandai_dataset(root, args.data, max_frames=args.max_frames, seed=args.seed)
        t_build = time.perf_counter() - t0
        arrays = dsmod.training_arrays(ds, n_components=args.components)
        Z, E = arrays.Z, arrays.E
        print(f"dataset: {len(ds.fragments)} fragments (5 contents x 12 styles, <= "
              f"{args.max_frames} frames), {len(ds.blends)} blends, labels by the simulated "
              f"annotator; z width {Z.shape[1]}; built in {t_build:.1f} s")  # fmt: skip
        print(f"label std over blends (flow/weight/time): {np.round(E.std(0), 3).tolist()}")
        report = evaluate_protocol(
            Z, E, n_splits=args.splits, test_size=args.test_size, seed=args.seed, n_jobs=args.jobs
        )
        print()
        print(report_to_markdown(report))
        retrain = time_retrain(Z, E)
        print_table(
            ["timing", "wall"],
            [[f"protocol: {args.splits} splits x 4 methods, n_jobs={args.jobs}",
              fmt_time(report["elapsed_s"])],
             ["  CPU time of its fits, summed over workers", fmt_time(report["cpu_s"])]]
            + [[f"one retrain on {len(Z)} blends, 10-fold tuning: {k}", fmt_time(v)]
               for k, v in retrain.items()],
            title="timings (shared machine: noisy)",
        )  # fmt: skip
        extra = {}
        if args.compare:
            kinds = ("ridge", "krr", "svr")
            variants = (
                ("no endpoints, mean prior", {"endpoints": False, "prior": "mean"}),
                ("endpoints, mean prior", {"endpoints": True, "prior": "mean"}),
                ("no endpoints, interp. prior", {"endpoints": False, "prior": "interpolation"}),
                ("endpoints, interp. prior", {"endpoints": True, "prior": "interpolation"}),
            )  # fmt: skip
            rows = []
            for name, params in variants:
                rep = evaluate_protocol(
                    Z, E, methods=kinds, n_splits=args.compare, test_size=args.test_size,
                    seed=args.seed, n_jobs=args.jobs, model_params={k: params for k in kinds},
                )  # fmt: skip
                extra[name] = rep
                for k in kinds:
                    m = rep["methods"][k]
                    rows.append([k, name] + [f"{m[f]['mse_mean']:.3f}" for f in
                                             ("flow", "weight", "time", "mean")])  # fmt: skip
            print_table(["model", "variant", "flow", "weight", "time", "mean"], rows,
                        title=f"options, {args.compare} splits (same splits for all)")  # fmt: skip
        if args.active:
            curves = active_vs_random(ds, arrays, seed=args.seed)
            extra["active"] = curves
            print_table(
                ["labels", "active MSE", "random MSE"],
                [[n, f"{a:.3f}", f"{r:.3f}"] for n, a, r in zip(
                    curves["active"]["n_labels"], curves["active"]["mse"],
                    curves["random"]["mse"], strict=True)],
                title="kernel ridge test MSE vs labels (pool of 200 blends, 5 runs)",
            )  # fmt: skip
        if args.out:
            (args.out / "report.json").write_text(report_to_json(report))
            if extra:
                blob = {
                    k: (json.loads(report_to_json(v)) if "methods" in v else v)
                    for k, v in extra.items()
                }
                (args.out / "extra.json").write_text(json.dumps(blob, indent=2))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
