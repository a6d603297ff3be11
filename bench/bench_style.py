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

from app.style import dataset as dsmod
from app.style.evaluation import evaluate_protocol, report_to_json, report_to_markdown
from app.style.models import MODEL_KINDS, make_model
from app.style.simulated import SimulatedAnnotator, label_items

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
) -> dsmod.Dataset:
    """Write the 60-fragment, ``count``-blend DATASET folder, labelled by the annotator."""
    from app.motion import bvh

    annotator = annotator or SimulatedAnnotator(seed=seed)
    root = Path(root)
    clusters = []
    for c, content in enumerate(CONTENTS):
        for style in STYLES:
            path = data_dir / f"dataset-1_{content}_{style}_001.bvh"
            m = bvh.parse(path.read_text())
            m = m.slice(0, min(m.n_frames, max_frames))
            dsmod.write_fragment(root, f"{content}_{style}", m)
            clusters.append(c)
    ds = dsmod.read_dataset(root)
    # fragment ids sort by content first, so the cluster list must follow that order
    by_id = {f"{c}_{s}": k for k, c in enumerate(CONTENTS) for s in STYLES}
    cl = np.array([by_id[f] for f in ds.fragment_ids])
    dsmod.generate_blends(ds, count, alpha_min=-0.25, alpha_max=1.25, seed=seed, clusters=cl)
    labels = label_items(annotator, ds.fragments)
    labels += label_items(annotator, {b.blend_id: ds.load_blend(b.blend_id) for b in ds.blends})
    dsmod.write_labels(root, labels)
    return dsmod.read_dataset(root)


def time_retrain(Z, E, kinds=MODEL_KINDS, repeats: int = 3, **params) -> dict:
    """Best-of-``repeats`` wall time (s) of one fit with 10-fold tuning, per kind."""
    out = {}
    for kind in kinds:
        best = np.inf
        for _ in range(repeats):
            t0 = time.perf_counter()
            make_model(kind, **({} if kind == "linear" else params)).fit(Z, E)
            best = min(best, time.perf_counter() - t0)
        out[kind] = best
    return out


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
        "--compare", action="store_true", help="also compare the endpoint and prior options"
    )
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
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
        print(
            f"dataset: {len(ds.fragments)} fragments, {len(ds.blends)} blends, "
            f"z width {Z.shape[1]}, built in {t_build:.1f} s"
        )
        print(f"label spread (std flow/weight/time): {np.round(E.std(0), 3).tolist()}")
        report = evaluate_protocol(
            Z, E, n_splits=args.splits, test_size=args.test_size, seed=args.seed, n_jobs=args.jobs
        )
        print()
        print(report_to_markdown(report))
        print(
            f"protocol: {args.splits} splits x {len(MODEL_KINDS)} methods in "
            f"{report['elapsed_s']:.1f} s with n_jobs={args.jobs}"
        )
        retrain = time_retrain(Z, E)
        print(
            "one retrain (10-fold tuning, best of 3): "
            + ", ".join(f"{k} {v:.3f} s" for k, v in retrain.items())
        )
        extra = {}
        if args.compare:
            for name, params in (
                ("endpoints", {"endpoints": True}),
                ("interpolation prior", {"prior": "interpolation"}),
                ("interpolation prior + endpoints", {"prior": "interpolation", "endpoints": True}),
            ):
                kinds = ("ridge", "krr", "svr")
                rep = evaluate_protocol(
                    Z,
                    E,
                    methods=kinds,
                    n_splits=args.splits,
                    test_size=args.test_size,
                    seed=args.seed,
                    n_jobs=args.jobs,
                    model_params={k: params for k in kinds},
                )
                extra[name] = rep
                print(f"\nwith {name}:")
                print(report_to_markdown(rep))
                print(f"({rep['elapsed_s']:.1f} s)")
        if args.out:
            (args.out / "report.json").write_text(report_to_json(report))
            if extra:
                (args.out / "compare.json").write_text(
                    json.dumps(
                        {k: json.loads(report_to_json(v)) for k, v in extra.items()}, indent=2
                    )
                )
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
