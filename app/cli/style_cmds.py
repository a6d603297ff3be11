"""Style-learning sub-commands: ``blends``, ``evaluate``, ``train``, ``predict``.

::

    motionstyle blends DATASET --count 105 --alpha-min -0.25 --alpha-max 1.25 --seed 0
    motionstyle evaluate DATASET --splits 500 --test-size 20 --seed 0 [--json R.json] [--plots DIR]
    motionstyle train DATASET --model krr -o model.joblib
    motionstyle predict model.joblib --pair I J --alpha A

The DATASET folder format is described in :mod:`app.style.dataset`; the folder is read and
written by :mod:`app.folders.dataset`, model files by :mod:`app.folders.artifacts`.
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

from app.style.vocabulary import ALPHA_RANGE, MODEL_KINDS

log = logging.getLogger(__name__)


def _test_size(text: str) -> float | int:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if value >= 1 and value.is_integer():
        return int(value)
    if 0 < value < 1:
        return value
    raise argparse.ArgumentTypeError("--test-size must be a count >= 1 or a fraction in (0, 1)")


def _components(text: str) -> int | None:
    if text == "auto":
        return None
    try:
        k = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError("--components must be an integer or 'auto'") from None
    if k < 1:
        raise argparse.ArgumentTypeError("--components must be >= 1")
    return k


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "blends",
        help="generate random content-matched space-time blends into DATASET",
        description="Draw random pairs of fragments of the same content cluster, blend them "
        "with random alpha, write blends/<id>.bvh and append rows to blends.csv. A draw "
        "whose blend would be shorter than 8 frames, or that repeats an earlier one, is "
        "replaced by another draw (the rule the service plans with).",
    )
    p.add_argument("dataset", type=Path, metavar="DATASET")
    p.add_argument("--count", type=int, default=105)
    p.add_argument("--alpha-min", type=float, default=ALPHA_RANGE[0])
    p.add_argument("--alpha-max", type=float, default=ALPHA_RANGE[1])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--clusters",
        type=int,
        default=None,
        help="number of content clusters (default: chosen by silhouette)",
    )
    p.add_argument("--content-from-id", action="store_true",
                   help="use the fragment id up to its first '_' as content cluster "
                   "instead of SSD clustering")  # fmt: skip
    p.set_defaults(func=cmd_blends)

    p = subparsers.add_parser(
        "evaluate",
        help="run the Table 1 protocol (repeated random splits) on DATASET",
        description="Fit and score the four style models on repeated random train/test "
        "splits of the labelled blends; tuning happens inside each training split.",
    )
    p.add_argument("dataset", type=Path, metavar="DATASET")
    p.add_argument("--splits", type=int, default=500)
    p.add_argument("--test-size", type=_test_size, default=20)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--jobs", type=int, default=1, help="worker processes (-1 = all cores)")
    p.add_argument("--components", type=_components, default=3,
                   help="PCA components of the content features")  # fmt: skip
    p.add_argument("--cv", type=int, default=10, help="tuning folds")
    p.add_argument("--methods", nargs="+", choices=MODEL_KINDS, default=list(MODEL_KINDS))
    p.add_argument("--json", type=Path, default=None, help="write the report as JSON")
    p.add_argument("--plots", type=Path, default=None,
                   help="write table1.png and figure1.png into this folder")  # fmt: skip
    p.set_defaults(func=cmd_evaluate)

    p = subparsers.add_parser(
        "train",
        help="train a style model on DATASET and save it as an artefact",
    )
    p.add_argument("dataset", type=Path, metavar="DATASET")
    p.add_argument("--model", choices=MODEL_KINDS, default="krr")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="MODEL.joblib")
    p.add_argument("--components", type=_components, default=3,
                   help="PCA components, or 'auto' to choose by cross-validation")  # fmt: skip
    p.add_argument("--cv", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--calibrate-experts",
        action="store_true",
        help="remove per-annotator offset and scale before averaging labels",
    )
    p.set_defaults(func=cmd_train)

    p = subparsers.add_parser(
        "predict",
        help="predict the Effort of the blend of two seed fragments",
    )
    p.add_argument("model", type=Path, metavar="MODEL.joblib")
    p.add_argument("--pair", nargs=2, required=True, metavar=("I", "J"),
                   help="fragment ids (file stems)")  # fmt: skip
    p.add_argument("--alpha", type=float, required=True)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_predict)


def cmd_blends(args) -> int:
    import numpy as np

    from app.folders.dataset import generate_blends, read_dataset

    ds = read_dataset(args.dataset)
    clusters = None
    if args.content_from_id:
        names = [f.split("_", 1)[0] for f in ds.fragment_ids]
        uniq = sorted(set(names))
        clusters = np.array([uniq.index(n) for n in names])
    rows = generate_blends(
        ds, args.count, alpha_min=args.alpha_min, alpha_max=args.alpha_max, seed=args.seed,
        clusters=clusters, n_clusters=args.clusters,
    )  # fmt: skip
    print(f"wrote {len(rows)} blends ({rows[0].blend_id} .. {rows[-1].blend_id}) to "
          f"{args.dataset / 'blends'}; blends.csv now has {len(ds.blends)} rows")  # fmt: skip
    return 0


def cmd_evaluate(args) -> int:
    from app.folders.dataset import read_dataset
    from app.style.artifacts import select_n_components
    from app.style.dataset import training_arrays
    from app.style.evaluation import evaluate_protocol, report_to_json, report_to_markdown

    ds = read_dataset(args.dataset)
    k = args.components
    if k is None:
        # chosen on all labelled rows before splitting: say so in the settings
        k, _ = select_n_components(ds, cv=args.cv, seed=args.seed)
    ta = training_arrays(ds, n_components=k)
    floor, source = _label_file_noise_floor(ds, ta.label_ids)
    report = evaluate_protocol(
        ta.Z, ta.E, methods=args.methods, n_splits=args.splits, test_size=args.test_size,
        seed=args.seed, n_jobs=args.jobs, cv=args.cv, noise_floor=floor,
        noise_floor_source=source,
    )  # fmt: skip
    report["settings"]["n_components"] = k
    report["settings"]["components_chosen_by_cv"] = args.components is None
    report["settings"]["dataset"] = str(args.dataset)
    print(report_to_markdown(report), end="")
    print(f"({report['elapsed_s']:.1f} s)")
    if args.json:
        args.json.write_text(report_to_json(report))
        print(f"report written to {args.json}")
    if args.plots:
        _write_plots(args.plots, report, ta, args)
    return 0


def _label_file_noise_floor(ds, blend_ids):
    """The noise floor from labels.csv's repeated ratings (rows with ``repeat`` 1, each
    paired with the same annotator's first rating of the item), else None."""
    from collections import Counter

    from app.style.headroom import noise_floor, repeat_pairs

    firsts = {(lab.item_id, lab.annotator) for lab in ds.labels if not lab.repeat}
    repeats = [lab for lab in ds.labels if lab.repeat and (lab.item_id, lab.annotator) in firsts]
    paired = {(lab.item_id, lab.annotator) for lab in repeats}
    rows = [lab for lab in ds.labels if not lab.repeat and (lab.item_id, lab.annotator) in paired]
    rows += repeats
    first, second = repeat_pairs(
        [lab.item_id for lab in rows], [lab.annotator for lab in rows], [lab.effort for lab in rows]
    )
    per_item = Counter(lab.item_id for lab in ds.labels if not lab.repeat)
    floor = noise_floor(first, second, [per_item[b] for b in blend_ids])
    return floor, f"{len(first)} repeated ratings in labels.csv"


def _write_plots(folder: Path, report: dict, ta, args) -> None:
    import numpy as np

    from app.style.inversion import style_curves
    from app.style.models import make_model
    from app.style.plots import effort_curves_png, table1_png

    folder.mkdir(parents=True, exist_ok=True)
    (folder / "table1.png").write_bytes(table1_png(report))
    model = make_model("krr", cv=args.cv, random_state=args.seed).fit(ta.Z, ta.E)
    seen, pairs = set(), []
    for i, j in ta.pairs:
        if (i, j) not in seen and len(pairs) < 3:
            seen.add((i, j))
            pairs.append((i, j))
    E_fill = np.nan_to_num(ta.E_seed)
    curves = style_curves(model, ta.C, E_fill, np.array(pairs, dtype=np.int64))
    labels = [f"{ta.fragment_ids[i]} / {ta.fragment_ids[j]}" for i, j in pairs]
    png = effort_curves_png(curves, labels=labels,
                            title="Kernel ridge regression: predicted Effort against alpha")
    (folder / "figure1.png").write_bytes(png)
    print(f"plots written to {folder / 'table1.png'} and {folder / 'figure1.png'}")


def cmd_train(args) -> int:
    from app.folders.artifacts import save_artifact_path
    from app.folders.dataset import read_dataset
    from app.style.artifacts import train_from_dataset

    ds = read_dataset(args.dataset)
    art = train_from_dataset(
        ds, args.model, n_components=args.components, cv=args.cv, seed=args.seed,
        calibrate_experts=args.calibrate_experts,
    )  # fmt: skip
    save_artifact_path(art, args.output)
    cv = art.cv_scores
    print(f"trained {art.kind} on {len(art.label_ids)} labelled blends "
          f"({art.basis.n_components} PCA components); {args.cv}-fold CV MSE "
          f"flow {cv['flow']:.3f} weight {cv['weight']:.3f} time {cv['time']:.3f}")  # fmt: skip
    print(f"hyperparameters: {json.dumps(art.hyperparameters)}")
    print(f"model written to {args.output}")
    return 0


def cmd_predict(args) -> int:
    from app.folders.artifacts import load_artifact_path

    art = load_artifact_path(args.model)
    e = art.predict_pair(args.pair[0], args.pair[1], args.alpha)
    if args.json:
        print(json.dumps({"flow": e[0], "weight": e[1], "time": e[2], "source": "model",
                          "kind": art.kind}))  # fmt: skip
    else:
        print(f"flow {e[0]:+.3f}  weight {e[1]:+.3f}  time {e[2]:+.3f}")
    return 0
