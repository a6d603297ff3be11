"""``motionstyle transfer``: restyle a BVH recording with a trained style model (sec. 7).

::

    motionstyle transfer INPUT.bvh --dataset DATASET --model model.joblib \\
        --flow F --weight W --time T -o OUT.bvh [--keyframes targets.json] [--report report.json]

The DATASET folder (`app.folders.dataset`) supplies the database fragments and their
Effort labels (fragments without a label are left out); the model file is a joblib
bundle ``{"model": estimator, "basis": ContentBasis dict, ...}`` or a bare fitted
estimator (the content basis is then refitted on the dataset's fragments, as training
does). ``--keyframes`` takes a JSON list ``[[time_s, [flow, weight, time]], ...]`` or
``[{"time_s": s, "flow": f, "weight": w, "time": t}, ...]`` (the API's keyframe objects),
optionally wrapped as ``{"keyframes": [...]}``, instead of one target.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from app.cli.errors import UsageError
from app.style.vocabulary import FACTORS


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "transfer",
        help="restyle a BVH recording to a target Effort (style transfer)",
        description=(
            "Segment INPUT.bvh against the dataset's fragments, replace each snippet by the "
            "blend of content-neighbours whose predicted Effort is closest to the target, "
            "and write the result on the input's skeleton and frame rate."
        ),
    )
    parser.add_argument("input", metavar="INPUT.bvh", type=Path)
    parser.add_argument("--dataset", required=True, type=Path, metavar="DATASET")
    parser.add_argument("--model", required=True, type=Path, metavar="MODEL.joblib")
    parser.add_argument("--flow", type=float, help="target Flow in [-3, 3]")
    parser.add_argument("--weight", type=float, help="target Weight in [-3, 3]")
    parser.add_argument("--time", type=float, help="target Time in [-3, 3]")
    parser.add_argument("--keyframes", type=Path, metavar="targets.json",
                        help="targets over time instead of --flow/--weight/--time")
    parser.add_argument("-o", "--output", required=True, type=Path, metavar="OUT.bvh")
    parser.add_argument("--report", type=Path, metavar="report.json",
                        help="write the JSON report here")
    parser.add_argument("--k-neighbours", type=int, default=None, metavar="K",
                        help="fragments searched per snippet (default: every fragment of "
                             "the matched content, 5 to 16)")
    parser.add_argument("--timing", choices=("blend", "input"), default="blend",
                        help="keep each blend's own timing (default) or the input's")
    parser.add_argument("--contacts", choices=("output", "input"), default="output",
                        help="detect foot contacts on the output (default) or the input")
    parser.add_argument("--no-feet", action="store_true", help="skip the foot-skate clean-up")
    parser.add_argument("--clip-to-reach", action="store_true",
                        help="clamp each snippet's target into the range its blends reach")
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")
    parser.set_defaults(func=run)


def parse_keyframes(text: str) -> list[tuple[float, tuple[float, float, float]]]:
    """Keyframes from JSON text (see the module notes); raises UsageError naming the entry."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise UsageError(f"keyframes: not JSON ({exc})") from None
    if isinstance(data, dict) and "keyframes" in data:
        data = data["keyframes"]
    if not isinstance(data, list) or not data:
        raise UsageError("keyframes: expected a non-empty JSON list")
    out = []
    for n, item in enumerate(data):
        try:
            if isinstance(item, dict):
                t = item["time_s"]
                effort = item["effort"] if "effort" in item else [
                    item["flow"], item["weight"], item["time"]
                ]
            else:
                t, effort = item
            e = tuple(float(x) for x in effort)
        except (KeyError, TypeError, ValueError) as exc:
            raise UsageError(
                f"keyframes[{n}]: expected [time_s, [flow, weight, time]] ({exc})"
            ) from None
        if len(e) != 3:
            raise UsageError(f"keyframes[{n}]: need 3 Effort values, got {len(e)}")
        out.append((float(t), e))
    return out


def load_model_bundle(path: Path):
    """``(model, basis_or_None)`` from a joblib file."""
    import joblib

    from app.style.features import ContentBasis

    obj = joblib.load(path)
    if isinstance(obj, dict):
        if "model" not in obj:
            raise UsageError(f"{path}: a model bundle needs a 'model' entry, has {sorted(obj)}")
        basis = obj.get("basis")
        if isinstance(basis, dict):
            basis = ContentBasis.from_dict(basis)
        return obj["model"], basis
    if not hasattr(obj, "predict"):
        raise UsageError(f"{path}: not a fitted style model ({type(obj).__name__})")
    return obj, None


def load_fragment_table(dataset_dir: Path, basis=None, *, n_components: int | None = None):
    """The fragments of a DATASET folder as a `FragmentTable` (loading only).

    Effort is the combined label of each fragment (NaN when it has none: the database
    leaves it out); content coefficients in ``basis`` (refitted on the fragments when
    None, as training does); action names from fragments.csv when the folder has it.
    """
    import numpy as np

    from app.folders import dataset as folder
    from app.style.dataset import content_sequences
    from app.style.experts import combine_labels
    from app.style.features import fit_content_basis
    from app.style.transfer.database import FragmentTable

    ds = folder.read_dataset(dataset_dir)
    ids = ds.fragment_ids
    items, E_items, _ = combine_labels(
        [lab.item_id for lab in ds.labels],
        [lab.annotator for lab in ds.labels],
        np.array([lab.effort for lab in ds.labels]).reshape(-1, 3),
    )
    effort = dict(zip(items, E_items, strict=True))
    seqs = content_sequences([ds.fragments[f] for f in ids])
    if basis is None:
        basis = fit_content_basis(seqs, min(n_components or 3, len(ids)))
    meta = folder.read_fragment_meta(dataset_dir)
    return FragmentTable(
        [ds.fragments[f] for f in ids],
        np.array([effort.get(f, (np.nan,) * 3) for f in ids], dtype=np.float64).reshape(-1, 3),
        basis.transform(seqs),
        list(ids),
        actions=[meta.get(f, {}).get("action") or None for f in ids],
    )


def format_report_table(report: dict) -> str:
    """The per-snippet report as a fixed-width text table."""
    head = (
        f"{'input':>11}  {'fragment':<20} {'pair':<41} {'alpha':>6}  "
        f"{'predicted (F W T)':>19}  {'target (F W T)':>19}  {'dist':>5}  {'ssd':>7}"
    )
    lines = [head, "-" * len(head)]
    for s in report["snippets"]:
        pred = " ".join(f"{s['predicted'][f]:+.2f}" for f in FACTORS)
        tgt = " ".join(f"{s['target'][f]:+.2f}" for f in FACTORS)
        pair = f"{s['pair'][0]}, {s['pair'][1]}"
        flag = ("  FAR" if s.get("far") else "") + (
            "  OUT OF REACH" if s.get("unreachable") else "")
        lines.append(
            f"{s['input_start']:>5}-{s['input_end']:<5}  {str(s['fragment'])[:20]:<20} "
            f"{pair[:41]:<41} {s['alpha']:>6.3f}  {pred:>19}  {tgt:>19}  "
            f"{s['distance']:>5.2f}  {s['content_ssd']:>7.3g}{flag}"
        )
    p = report["predicted"]
    lines.append("-" * len(head))
    lines.append(
        "output: {} frames ({} input), predicted Effort flow {:+.2f} weight {:+.2f} time "
        "{:+.2f}".format(report["output_frames"], report["input_frames"], p["flow"],
                         p["weight"], p["time"])
    )
    lines.append(
        "join speed ratio {:.2f}; foot skating {:.3g} -> {:.3g}".format(
            report["join_speed_ratio"], report["foot_skating"]["before"],
            report["foot_skating"]["after"])
    )
    for w in report.get("warnings", []):
        lines.append(f"warning: {w}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from app.motion import bvh
    from app.style.transfer.pipeline import restyle
    from app.style.transfer.synthesis import DEFAULT_K_NEIGHBOURS

    factors = (args.flow, args.weight, args.time)
    if args.keyframes is not None:
        if any(f is not None for f in factors):
            raise UsageError("give either --keyframes or --flow/--weight/--time, not both")
        keyframes = parse_keyframes(args.keyframes.read_text())
        target = None
    else:
        if any(f is None for f in factors):
            raise UsageError("--flow, --weight and --time are all required without --keyframes")
        keyframes = None
        target = factors
    model, basis = load_model_bundle(args.model)
    fragments = load_fragment_table(args.dataset, basis)
    Y = bvh.parse(args.input.read_text())

    def progress(fraction: float, message: str) -> None:
        if not args.quiet:
            print(f"[{fraction * 100:5.1f}%] {message}", file=sys.stderr, flush=True)

    result = restyle(
        Y,
        fragments,
        model,
        target,
        keyframes=keyframes,
        k_neighbours=args.k_neighbours or DEFAULT_K_NEIGHBOURS,
        timing=args.timing,
        clean_feet=not args.no_feet,
        contacts=args.contacts,
        clip_to_reach=args.clip_to_reach,
        progress=progress,
    )
    args.output.write_text(bvh.dumps(result.motion))
    report = result.report.to_dict()
    if args.report is not None:
        args.report.write_text(json.dumps(report, indent=2))
    print(format_report_table(report))
    return 0
