"""End-to-end style transfer benchmark (paper sec. 7, `app.style.transfer.pipeline`).

Database: the 60-fragment Bandai DATASET of ``bench.bench_style`` (walk, run, bow, bye,
guide x 12 styles, first 120 frames of each ``_001`` take), labelled by the simulated
annotator, and a kernel ridge model trained on its labelled blends (10-fold tuning).
Input: 60 s at 30 fps (1,800 frames) of motion the database never saw (the ``_002`` walk
takes and the bow/bye/guide frames after the first 120 of each ``_001`` take), in many
styles, concatenated as one pose array and decoded once, so it is one recording.
Target: Effort (2, -1, -1.5).

Prints the wall time of `transfer_style` (best of ``--repeats`` after a warm-up) with its
breakdown (segmentation, neighbours, search, synthesis, clean-up), and the transfer's
quality figures: snippets, join speed ratio, foot skating before/after, the model's
predicted Effort of the output against the Effort of the input (the frame-weighted labels
of the matched database fragments, the acceptance criterion), how many snippets put alpha at
an end of its range, and the simulated annotator's rating of the input and of the output.

The database learns a content metric from its fragments' contents
(`app.motion.content_metric`, as the service does from action names; ``--plain-features``
switches it off). Measured: input frames matched to a fragment of their own content 83 %
with it, 34 % without (walks matched to bows and runs); with the action names the
content-neighbours come from the fragment's own content first, so no chosen pair mixes two
contents (1 of 12 did before). Right content costs style reach: predicted distance of the
output to the target 2.50 against 3.41 for the input's matched fragments (plain: 1.34
against 1.81), simulated rating of the whole output 2.71 and per snippet 2.27 against the
input's 2.38 and 1.82 (plain: 2.67 and 1.64 against 2.38 and 1.90), alpha at an end of its
range in 12 of 12 snippets (plain: 9). Other targets (``--target``; distances of the
simulated rating of the whole motion, input -> output, and of the per-snippet rating): the
database's mean Effort (0.09, 0.10, -0.16) 1.37 -> 1.63 and 2.07 -> 1.53; its 90th
percentile per factor (1.5, 2.3, 2.65) 5.19 -> 5.46 and 5.72 -> 4.94; its 10th percentile
(-1.59, -1.99, -2.43) 2.19 -> 1.95 and 2.17 -> 2.35. The per-snippet rating moves towards
the target for two of the four targets, the whole-motion rating for one.

Why the annotator's rating moves less than the prediction (measured with plain features,
each suspect switched off alone; distances to the target of the whole output / the
frame-weighted per-snippet rating, default 2.67 / 1.64, input 2.38 / 1.90):

* foot clean-up off 2.60 / 1.61, join smoothing off 2.88 / 1.50: small either way;
  rating the snippets' pooled descriptors without any derivative across a join gives
  3.03 (input 2.78), so the joins are not what keeps the whole output far.
* ``timing="input"`` 2.38 / 1.31, but only because resampling the 120-frame blends to
  longer snippets slows them down, and the target (free, light, sustained) is slow
  motion; the model does not see that change.
* alpha range [0, 1] 2.64 / 1.58, [-1, 2] 3.33 / 2.55: alpha sits at an end of the
  range in most snippets, where the model extrapolates; rating each raw blend alone
  (no joins, no clean-up) gives a frame-weighted model error of 0.77 Effort units and
  distance 2.22 where the model predicts 1.70.
* reach: the best blend of the K = 5 neighbours on a 7-step alpha grid, rated by the
  annotator, is at a mean per-snippet distance of 1.92 (the raw blends chosen 2.22,
  the input snippets 2.40); a walk's neighbours reach no closer than 2.79 and a run's
  than 6.03, and the whole-motion rating pools descriptors over all frames, so these
  energetic snippets weigh most in it. K = 12 gives 2.47 / 1.51.
* the input's later parts of takes are not in the 120-frame database fragments, so
  several snippets are matched to another content (a happy walk to a run).

Run: ``.venv/bin/python -m bench.bench_transfer [--repeats 3] [--seconds 60]
[--target F W T] [--plain-features]``.
"""

from __future__ import annotations

import argparse
import logging
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from app.motion import bvh, pose
from app.style import dataset as dsmod
from app.style.inversion import ALPHA_RANGE
from app.style.models import make_model
from app.style.simulated import SimulatedAnnotator
from app.style.transfer.database import build_database
from app.style.transfer.pipeline import transfer_style
from bench.common import fmt_time, matmul_gflops, print_table

REPO = Path(__file__).resolve().parent.parent
BANDAI = REPO.parent / "shared" / "data" / "bandai-namco-1" / "data"
TARGET = (2.0, -1.0, -1.5)
INPUT_STYLES = (
    "happy", "sad", "proud", "old", "angry", "childish", "tired", "feminine",
    "masculinity", "active", "normal", "not-confident", "musical", "giant", "chimpira",
)  # fmt: skip
#: frames of each ``_001`` take that are in the database (bench_style's ``max_frames``)
DB_FRAMES = 120


def input_pieces(data_dir: Path):
    """Motion never seen by the database, in a fixed order, with its content: the ``_002``
    walk takes and the frames after the first ``DB_FRAMES`` of the bow/bye/guide ``_001``
    takes."""
    for style in INPUT_STYLES:
        walk = data_dir / f"dataset-1_walk_{style}_002.bvh"
        if walk.is_file():
            yield "walk", bvh.parse(walk.read_text())
        for content in ("bow", "bye", "guide"):
            path = data_dir / f"dataset-1_{content}_{style}_001.bvh"
            if path.is_file():
                m = bvh.parse(path.read_text())
                if m.n_frames >= DB_FRAMES + 60:
                    yield content, m.slice(DB_FRAMES)


def build_input(data_dir: Path, seconds: float):
    """A continuous recording of about ``seconds`` (unseen pieces concatenated as one pose
    array and decoded once) and the content of each of its frames."""
    poses, contents, like, n = [], [], None, 0
    for content, m in input_pieces(data_dir):
        like = like or m
        poses.append(pose.encode(m))
        contents += [content] * m.n_frames
        n += m.n_frames
        if n >= seconds * m.fps:
            T = int(round(seconds * m.fps))
            return pose.decode(np.concatenate(poses)[:T], like), np.array(contents[:T])
    raise FileNotFoundError(f"not enough unseen takes in {data_dir} for {seconds} s")


def content_kept(report, contents: np.ndarray) -> float:
    """Share of input frames whose snippet was matched to a fragment of their own content
    (fragment ids are ``"<content>_<style>"``)."""
    right = sum(
        int(np.sum(contents[s.input_start : s.input_end] == str(s.fragment).split("_", 1)[0]))
        for s in report.snippets
    )
    return right / len(contents)


def build(data_dir: Path, seed: int, *, content_metric: bool = True):
    """The database (with a content metric learned from the fragments' contents, as the
    service learns it from their action names, unless ``content_metric`` is False) and
    the trained model."""
    from bench.bench_style import build_bandai_dataset

    with tempfile.TemporaryDirectory() as tmp:
        ds = build_bandai_dataset(Path(tmp) / "dataset", data_dir, seed=seed)
        arrays = dsmod.training_arrays(ds, n_components=3)
    model = make_model("krr", random_state=0, endpoints=True).fit(arrays.Z, arrays.E)
    ids = arrays.fragment_ids
    contents = [f.split("_", 1)[0] for f in ids] if content_metric else None  # "walk_happy"
    db = build_database(
        [ds.fragments[f] for f in ids], arrays.E_seed, arrays.C, ids=ids, content_labels=contents
    )
    return db, model


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench.bench_transfer",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=BANDAI)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--target", type=float, nargs=3, default=TARGET,
                        metavar=("FLOW", "WEIGHT", "TIME"), help="target Effort")
    parser.add_argument("--plain-features", action="store_true",
                        help="match on the unweighted content features (no learned metric)")
    args = parser.parse_args(argv)
    # far snippets are counted in the summary; one warning per repeat would only clutter it
    logging.basicConfig(level=logging.ERROR, format="%(asctime)s %(name)s %(message)s")
    if not args.data.is_dir():
        print(f"bench_transfer: corpus not found at {args.data}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    db, model = build(args.data, args.seed, content_metric=not args.plain_features)
    t_build = time.perf_counter() - t0
    Y, contents = build_input(args.data, args.seconds)
    print(f"database: {db.n_fragments} fragments ({sum(m.n_frames for m in db.motions)} "
          f"frames), model krr; built and trained in {t_build:.1f} s")
    print(f"input: {Y.n_frames} frames ({Y.duration:.1f} s at {Y.fps:.0f} fps), target "
          f"{tuple(args.target)}")

    transfer_style(Y, db, model, args.target)  # warm-up: numba caches, BLAS threads
    best, result = np.inf, None
    for _ in range(args.repeats):
        t1 = time.perf_counter()
        res = transfer_style(Y, db, model, args.target)
        elapsed = time.perf_counter() - t1
        if elapsed < best:
            best, result = elapsed, res
    rep = result.report
    print_table(
        ["stage", "seconds"],
        [[stage, f"{rep.timings_s[stage]:.3f}"]
         for stage in ("segmentation", "neighbours", "search", "synthesis", "clean_up")]
        + [["total", f"{best:.3f}"]],
        title=(f"\ntransfer_style: best of {args.repeats} after warm-up ({fmt_time(best)}); "
               f"machine matmul {matmul_gflops():.0f} GFLOP/s"),
    )
    ann = SimulatedAnnotator(seed=args.seed, noise_std=0.0)
    e_in = ann.rate_motion("input", Y)
    e_out = ann.rate_motion("output", result.motion)
    tgt = np.asarray(args.target)
    print(f"\nsnippets {len(rep.snippets)}, output {rep.output_frames} frames, "
          f"far snippets {sum(s.far for s in rep.snippets)}")
    print(f"input frames matched to a fragment of their own content: "
          f"{content_kept(rep, contents):.0%}")
    print(f"join speed ratio {rep.join_speed_ratio:.2f}; foot skating "
          f"{rep.foot_skating_before:.2f} -> {rep.foot_skating_after:.2f} cm/s")
    lengths = np.array([s.input_end - s.input_start for s in rep.snippets], float)
    matched = np.array([db.effort[db.ids.index(s.fragment)] for s in rep.snippets])
    e_match = np.average(matched, axis=0, weights=lengths)
    print(f"predicted Effort of the output {np.round(rep.predicted, 2).tolist()} (distance "
          f"to target {np.linalg.norm(np.subtract(rep.predicted, tgt)):.2f}); Effort of the "
          f"input (matched fragments, frame-weighted) {np.round(e_match, 2).tolist()} "
          f"(distance {np.linalg.norm(e_match - tgt):.2f})")
    lo, hi = ALPHA_RANGE
    at_end = sum(min(abs(s.alpha - lo), abs(s.alpha - hi)) < 1e-6 for s in rep.snippets)
    print(f"alpha at an end of [{lo}, {hi}] in {at_end} of {len(rep.snippets)} snippets")
    print(f"simulated rating of the whole motion: input {np.round(e_in, 2).tolist()} "
          f"(distance to target {np.linalg.norm(e_in - tgt):.2f}), output "
          f"{np.round(e_out, 2).tolist()} (distance {np.linalg.norm(e_out - tgt):.2f})")
    # the whole-motion rating is dominated by the transitions between contents (jerk);
    # rating each snippet alone compares the styles themselves
    w = np.array([s.input_end - s.input_start for s in rep.snippets], float)
    r_in = np.average([ann.rate_motion("in", Y.slice(s.input_start, s.input_end))
                       for s in rep.snippets], axis=0, weights=w)
    r_out = np.average([ann.rate_motion("out", result.motion.slice(s.output_start,
                                                                   s.output_end))
                        for s in rep.snippets], axis=0, weights=w)
    print(f"simulated rating per snippet (frame-weighted mean): input "
          f"{np.round(r_in, 2).tolist()} (distance {np.linalg.norm(r_in - tgt):.2f}), output "
          f"{np.round(r_out, 2).tolist()} (distance {np.linalg.norm(r_out - tgt):.2f})")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
