"""Style transfer benchmark (paper sec. 7, `app.style.transfer.pipeline`): does a transfer
move the style towards what was asked, and how far can the figures be trusted?

Database: the 60-fragment Bandai DATASET of ``bench.bench_style`` (walk, run, bow, bye,
guide x 12 styles, first 120 frames of each ``_001`` take), labelled by the simulated
annotator (noise 0.3), a kernel ridge model trained on its 105 labelled blends, a content
metric learned from the fragments' contents (``--plain-features`` switches it off).
Part (c) has its own database of the same 60 ``_001`` takes whole (its own blends, labels
and model): its targets rate whole takes, and first-120-frame fragments do not hold what
they rate (a bye take runs 110-328 frames, a style changes a clip's duration).
Long input: 60 s at 30 fps of motion the database never saw (the ``_002`` walk takes and
the bow/bye/guide frames after the first 120 of each ``_001`` take, 15 styles), decoded
once as one recording. Every distance is Euclidean, in Effort units, from the noise-free
simulated rating (`bench.bench_transfer_eval`); a *reachable* target is the noise-free
rating of an actual blend of two same-content neighbours at alpha0 ~ U[0.1, 0.9].
Parts (``--parts rater,model,a,b,c,d,speed``; figures of one run, seed 0):

* rater: moved 20 m the rating changes by 2.6e-13, turned 90 degrees by 3.3e-15 (no
  artefact left); it is close to linear in alpha: seed ratings interpolated linearly vs
  blend ratings (25 pairs x 7 alphas in [-0.25, 1.25]) R^2 0.96 / 0.98 / 0.98 (flow,
  weight, time). Noise floor: a rating with the default noise 0.3 lies 0.48 from the
  noise-free one on average (90th percentile 0.73), so with a noisy rater no distance
  below ~0.5 can be told apart from a perfect hit.
* model: held-out error (f against the noise-free rating of the blend, 25 same-content
  pairs) by alpha -0.25: 0.59, -0.1: 0.48, 0: 0.45, 0.25: 0.42, 0.5: 0.44, 0.75: 0.44,
  1: 0.48, 1.1: 0.46, 1.25: 0.64; interior 0.44, range ends 0.62. The excess at the ends
  fits 2.4 * excess^2 (3.2 on the blend set drawn before the one blend planner, which
  `app.style.inversion.EXTRAPOLATION_PENALTY` keeps).
* (a) eq. 12 on 60 reachable targets (one per fragment), chosen blend synthesized and
  rated: with the guard 87 % within 0.5, median 0.25, mean 0.31, p90 0.54, alpha at an
  end of the range 0 % (outside [0, 1] 23 %); plain eq. 12 85 %, 0.30, 0.34, 0.59, 15 %;
  alpha restricted to [-0.1, 1.1] 85 %, 0.27, 0.32, 0.59, 23 % at its ends. Rated with
  noise the median is 0.50 (floor 0.48); the model predicts a median distance of 0.13.
  Acceptance (>= 80 %, median <= 0.35, ends <= 10 %) met.
* (b) 60 s input, segmented once, a reachable target per snippet from its matched
  fragment's neighbours, passed as an (F_in, 3) trajectory: frame-weighted distance of
  each output slice's rating to its target 0.55 against the input snippets' 1.52 (0.36 x),
  11 of 12 snippets closer (not: a bye, 0.24 -> 1.07, whose standalone blend is as far);
  with noise 0.74. Plain eq. 12 0.56; no joins and no foot clean-up 0.53 (the standalone
  blends 0.53); drift 0.03, largest 0.07. Acceptance (<= 0.5 x, >= 10 of 12) met. The
  blend set the model learns from moves these figures: on the set drawn before the one
  blend planner (`app.style.blend_plan`; same seed, other draws) the output was 0.39
  (0.26 x), 10 of 12, the standalone blends 0.38 from their targets.
* joins keep each snippet's style (distance of a slice's rating from its standalone blend,
  same pair and alpha, no joins/feet): frame-weighted 0.03, largest 0.07. With the
  database's seed 1 and 2 (other blends, model and targets) the largest is higher, up to
  0.24 (seed 1, a guide and a walk; see `app.style.transfer.feet`). Before this bench's
  fixes (even split of each jump, 6-30 frames, every contact pinned with a 4-frame fade):
  0.39, largest 1.46, bye 1.02-1.28 and guide 1.46; join smoothing alone 1.16 / 0.83 /
  1.25 for them. Spreading wider alone (30-60 frames) brought them to 0.49 / 0.25 /
  0.57; sharing each jump by width times the pieces' activity (`joins._left_share`) to
  0.00-0.19. What was left came from the foot clean-up of the walks (Weight +0.10-0.15):
  each pin faded out and in again within 4 frames, so the swinging foot hurried back to
  its own path and out again, and pinning asked nearly straight legs to straighten, where
  the knee snaps. Longer fades (8, 12 frames) made the walks worse (0.57, 0.63); pinning
  only contacts where the foot slides >= 1 cm gave 0.18 (>= 2 cm 0.20, skating
  5.1 cm/s); carrying the correction over the swing (`app.motion.ik`, ``carry_frames``)
  0.15 with the same contacts and 0.14 pinning every contact of 3+ frames; softening the
  leg's last 4 % of reach (``soft``) 0.07 on the current blend set (0.09 without). Foot
  skating 7.2 -> 3.9-4.1 cm/s, against 3.7 with the 1 cm rule. Target 0.15 met at seed 0.
* (c) whole walk/bow/bye takes of the three performers no fragment comes from (musical,
  giant, chimpira) towards the rating of the same content's take by each of the 12
  database styles (108 cases), on the whole-take database: output closer than the input
  in 93 %, mean distance 0.36 against 1.42 (0.26 x); walk 1.12 -> 0.48 (83 % closer),
  bow 1.37 -> 0.39 (97 %), bye 1.77 -> 0.22 (97 %); with noise 0.62. Acceptance
  (>= 90 % closer, <= 0.6 x) met at seed 0; seeds 1 and 2 (other blends and model, before
  the soft reach) 94 % / 0.22 x and 87 % / 0.27 x, so the 90 % line is within the
  bench's own spread. On the blend set drawn before the one blend planner: 94 %, 0.21 x.
  The cases not closer are walks already near their target, left a little farther (the
  model's error, 0.44 inside [0, 1]). What got there (one change
  at a time): K = 5 on the 120-frame database 76 %, 0.88 (0.62 x; walk 72 %, bow 97 %, bye
  58 %); whole takes, K = 5: 79 %, 0.81 (0.57 x; bye 42 %): every bye take is one snippet
  matched to bye_masculinity or bye_childish, and the output was the same for every input
  performer: 0.02-0.08 from the 4 target styles in that fragment's 5 candidates, 1.0-2.6
  from the others. All 12 takes of the content as candidates (the default now) on the
  120-frame database: 88 %, 0.35 (0.25 x; walk 72 %); on whole takes 94 %, 0.20 x.
  Measured and not adopted: ``timing="input"`` (resampling each blend to the snippet's
  length takes the performer's timing away, which the rating reads): 55 %, 0.89 x on
  whole takes (54 %, 0.77 x on 120 frames); per-snippet targets, each snippet aimed at the
  rating of the same share (in order) of the target take: 78 %, 0.57 x (76 %, 0.62 x on
  120 frames), no change, as most takes are one snippet (2 only for musical's walk, whose
  tail matches a guide fragment).
* (d) target (2, -1, -1.5): 10 of 12 snippets flagged unreachable, all 9 walk and run
  snippets (walks 2.02, the run 4.81 from the reachable set), the guide 0.59; the 2 byes
  are reachable (0.37) with all 12 bye takes as candidates; rated distance input 3.31,
  output 2.61.
* speed: `transfer_style` on the 60 s input, best of 3 after a warm-up, 0.64 s
  (segmentation 0.20, search 0.22, synthesis 0.05, clean-up 0.08) with the shared machine
  at 28 GFLOP/s; earlier 1.55 s at 18 GFLOP/s (12 candidates are 132 pairs against 20 for
  K = 5, and snippets of one content share one grid).

What was short and why (measured): (c) fell short because K = 5 content-neighbours of
the matched fragment left the target style's own take out of most candidate sets, and
because 120-frame fragments do not hold what a whole-take target rates; what is left
(0.29) is mostly the model's error (0.42 in [0, 1]). With unreachable targets (d) the
slices drift more from their standalone blends (0.47, largest 0.88): the chosen blends
sit at alpha far apart from snippet to snippet, so the jumps at the joins are larger.

Run: ``.venv/bin/python -m bench.bench_transfer [--parts ...] [--repeats 3] [--seconds 60]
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
from app.style.inversion import EXTRAPOLATION_PENALTY
from app.style.models import make_model
from app.style.transfer.database import build_database
from app.style.transfer.pipeline import transfer_style
from app.style.vocabulary import ALPHA_RANGE
from bench import bench_transfer_eval as ev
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
#: ``max_frames`` of (c)'s database: whole ``_001`` takes, what (c)'s targets rate
WHOLE_TAKES = 100_000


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


def build(data_dir: Path, seed: int, *, content_metric: bool = True, max_frames: int = DB_FRAMES):
    """The database (with a content metric learned from the fragments' contents, as the
    service learns it from their action names, unless ``content_metric`` is False) and
    the trained model; fragments are the first ``max_frames`` of each ``_001`` take
    (`WHOLE_TAKES` for whole takes, the database of (c))."""
    from bench.bench_style import build_bandai_dataset

    with tempfile.TemporaryDirectory() as tmp:
        ds = build_bandai_dataset(Path(tmp) / "dataset", data_dir, seed=seed, max_frames=max_frames)
        arrays = dsmod.training_arrays(ds, n_components=3)
    model = make_model("krr", random_state=0, endpoints=True).fit(arrays.Z, arrays.E)
    ids = arrays.fragment_ids
    contents = [f.split("_", 1)[0] for f in ids] if content_metric else None  # "walk_happy"
    db = build_database(
        [ds.fragments[f] for f in ids], arrays.E_seed, arrays.C, ids=ids, content_labels=contents
    )
    return db, model


PARTS = ("rater", "model", "a", "b", "c", "d", "speed")


def _f(x) -> str:
    return f"{x:.2f}"


def part_rater(db) -> None:
    rc = ev.rater_checks(db)
    print(
        f"\n[rater] largest rating change, 60 fragments: moved 20 m {rc.move_change:.1e}, "
        f"turned 90 deg {rc.turn_change:.1e}; linear in alpha (seed ratings interpolated "
        f"vs blend ratings, 25 pairs x 7 alphas in [-0.25, 1.25]): R^2 flow/weight/time "
        f"{rc.r2}, all {rc.r2_all:.3f}; noise floor (noise 0.3 per factor): a noisy rating "
        f"lies {rc.noise_floor:.2f} from the noise-free one on average (90th pct "
        f"{rc.noise_floor_p90:.2f})"
    )


def part_model(db, model) -> None:
    alphas = (-0.25, -0.1, 0.0, 0.25, 0.5, 0.75, 1.0, 1.1, 1.25)
    err = ev.model_error_by_alpha(db, model, alphas)
    print(
        "\n[model] held-out error by alpha (mean distance of f from the noise-free rating "
        "of the blend, 25 same-content pairs): "
        + ", ".join(f"{a:g}: {e:.2f}" for a, e in err.items())
    )
    inner = min(err[0.0], err[1.0])
    fit = np.mean([(err[-0.25] - err[0.0]) / 0.0625, (err[1.25] - err[1.0]) / 0.0625])
    print(
        f"  interior [0, 1] {np.mean([err[a] for a in alphas if 0 <= a <= 1]):.2f}, "
        f"range ends {np.mean([err[-0.25], err[1.25]]):.2f}; excess cost fitted as "
        f"(err(end) - err(0|1)) / 0.25^2 = {fit:.1f} (EXTRAPOLATION_PENALTY "
        f"{EXTRAPOLATION_PENALTY}; min interior {inner:.2f})"
    )


def part_a(db, model, seed: int) -> None:
    print("\n[a] eq. 12 on 60 reachable targets (one per fragment), chosen blend rated:")
    rows = []
    for name, inv in (
        ("guard (default)", {"extrapolation_penalty": EXTRAPOLATION_PENALTY}),
        ("plain eq. 12", {}),
        ("alpha in [-0.1, 1.1]", {"alpha_range": (-0.1, 1.1)}),
    ):
        r = ev.inversions(db, model, 60, seed, **inv)
        lo, hi = inv.get("alpha_range", ALPHA_RANGE)
        s = r.summary()
        ends = np.mean([ev.at_end(a, lo, hi) for a in r.alphas])
        rows.append(
            [
                name,
                f"{s['within_0.5']:.0%}",
                _f(s["median"]),
                _f(s["mean"]),
                _f(s["p90"]),
                _f(s["median_noisy"]),
                _f(s["median_predicted"]),
                f"{ends:.0%}",
                f"{s['alpha_outside_01']:.0%}",
            ]
        )
    print_table(
        [
            "eq. 12",
            "<= 0.5",
            "median",
            "mean",
            "p90",
            "median (noisy)",
            "predicted",
            "alpha at end",
            "outside [0,1]",
        ],
        rows,
    )
    print(
        "  acceptance: >= 80 % within 0.5, median <= 0.35, alpha at an end <= 10 %; "
        "noisy = rated with noise 0.3, whose own floor is ~0.48"
    )


def _slices_line(name: str, sl) -> list:
    d_in, d_out, drift = sl.d_in(), sl.d_out(), sl.join_drift()
    return [
        name,
        _f(sl.weighted(d_in)),
        _f(sl.weighted(d_out)),
        _f(sl.weighted(d_out) / sl.weighted(d_in)),
        f"{int((d_out < d_in).sum())}/{len(d_in)}",
        _f(sl.weighted(np.linalg.norm(sl.r_out_noisy - sl.targets, axis=1))),
        _f(sl.weighted(sl.d_alone())),
        _f(sl.weighted(drift)),
        _f(drift.max()),
    ]


SLICE_COLS = [
    "run",
    "input",
    "output",
    "ratio",
    "closer",
    "output (noisy)",
    "alone",
    "drift",
    "max drift",
]


def part_b(db, model, Y, seed: int) -> None:
    traj = ev.per_snippet_targets(db, Y, model, seed)
    rows, last = [], None
    for name, opts in (
        ("default", {}),
        ("plain eq. 12", {"extrapolation_penalty": 0.0}),
        ("no joins, no feet", {"join_frames": 0, "clean_feet": False}),
    ):
        res = transfer_style(Y, db, model, traj, **opts)
        sl = ev.slices(db, Y, res, "b")
        rows.append(_slices_line(name, sl))
        last = last or sl
    print_table(
        SLICE_COLS,
        rows,
        title="\n[b] 60 s input, a reachable target per snippet "
        "(frame-weighted distance of each slice's rating to its target; alone = its "
        "standalone blend, drift = slice vs standalone blend)",
    )
    print(
        "  per snippet (default): "
        + "; ".join(
            f"{c} {a:.2f}->{b:.2f} (drift {d:.2f})"
            for c, a, b, d in zip(
                last.contents, last.d_in(), last.d_out(), last.join_drift(), strict=True
            )
        )
    )
    print("  acceptance: output <= 0.5 x input, >= 10 of 12 snippets closer; drift <= 0.15")


def part_c(whole, db, model, data_dir: Path) -> None:
    """(c) on the whole-take database ``whole`` = (database, model); the 120-frame
    database ``db`` with ``model`` for comparison."""
    rows = []
    for name, (d, m), opts in (
        ("default (whole takes)", whole, {}),
        ("whole takes, K = 5", whole, {"k_neighbours": 5}),
        ("120-frame database", (db, model), {}),
        ("120-frame database, K = 5", (db, model), {"k_neighbours": 5}),
    ):
        s = ev.whole_take_summary(ev.whole_takes(d, m, data_dir, **opts))
        rows.append(
            [
                name,
                s["n"],
                f"{s['closer']:.0%}",
                _f(s["mean_in"]),
                _f(s["mean_out"]),
                _f(s["ratio"]),
                _f(s["mean_out_noisy"]),
                _f(s["drift"]),
            ]
            + [f"{i:.2f}->{o:.2f} ({c:.0%})" for i, o, c in s["by_content"].values()]
        )
    print_table(
        [
            "run",
            "cases",
            "closer",
            "input",
            "output",
            "ratio",
            "output (noisy)",
            "drift",
            *[f"{c} in->out (closer)" for c in s["by_content"]],
        ],
        rows,
        title="\n[c] whole walk/bow/bye takes of musical, giant, chimpira -> the "
        "rating of the same content by each of the 12 database styles",
    )
    print("  acceptance: closer in >= 90 %, mean output distance <= 0.6 x input's")


def part_d(db, model, Y, contents) -> None:
    res = transfer_style(Y, db, model, TARGET)
    sl = ev.slices(db, Y, res, "d")
    print(
        f"\n[d] target {TARGET}: "
        + "; ".join(
            f"{c} {'UNREACHABLE' if u else 'reachable'} {r:.2f}"
            for c, u, r in zip(sl.contents, sl.unreachable, sl.reach_distance, strict=True)
        )
    )
    loco = [u for c, u in zip(sl.contents, sl.unreachable, strict=True) if c in ("walk", "run")]
    print(
        f"  walk/run snippets flagged unreachable: {sum(loco)} of {len(loco)}; rated "
        f"distance input {sl.weighted(sl.d_in()):.2f}, output {sl.weighted(sl.d_out()):.2f}; "
        f"drift {sl.weighted(sl.join_drift()):.2f} (max {sl.join_drift().max():.2f})"
    )


def part_speed(db, model, Y, contents, repeats: int, target) -> None:
    transfer_style(Y, db, model, target)  # warm-up: numba caches, BLAS threads
    best, result = np.inf, None
    for _ in range(repeats):
        t1 = time.perf_counter()
        res = transfer_style(Y, db, model, target)
        elapsed = time.perf_counter() - t1
        if elapsed < best:
            best, result = elapsed, res
    rep = result.report
    print_table(
        ["stage", "seconds"],
        [
            [stage, f"{rep.timings_s[stage]:.3f}"]
            for stage in ("segmentation", "neighbours", "search", "synthesis", "clean_up")
        ]
        + [["total", f"{best:.3f}"]],
        title=(
            f"\n[speed] transfer_style: best of {repeats} after warm-up ({fmt_time(best)}); "
            f"machine matmul {matmul_gflops():.0f} GFLOP/s"
        ),
    )
    print(
        f"snippets {len(rep.snippets)}, output {rep.output_frames} frames, far snippets "
        f"{sum(s.far for s in rep.snippets)}; input frames matched to a fragment of their "
        f"own content {content_kept(rep, contents):.0%}; join speed ratio "
        f"{rep.join_speed_ratio:.2f}; foot skating {rep.foot_skating_before:.2f} -> "
        f"{rep.foot_skating_after:.2f} cm/s"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="bench.bench_transfer", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--data", type=Path, default=BANDAI)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--target",
        type=float,
        nargs=3,
        default=TARGET,
        metavar=("FLOW", "WEIGHT", "TIME"),
        help="target Effort of [speed]",
    )
    parser.add_argument(
        "--plain-features",
        action="store_true",
        help="match on the unweighted content features (no learned metric)",
    )
    parser.add_argument(
        "--parts",
        default=",".join(PARTS),
        help=f"comma-separated parts to run, of {','.join(PARTS)}",
    )
    args = parser.parse_args(argv)
    parts = [p for p in args.parts.split(",") if p]
    if unknown := set(parts) - set(PARTS):
        parser.error(f"unknown parts {sorted(unknown)}; choose from {PARTS}")
    # far and unreachable snippets are counted in the report; warnings would clutter it
    logging.basicConfig(level=logging.ERROR, format="%(asctime)s %(name)s %(message)s")
    if not args.data.is_dir():
        print(f"bench_transfer: corpus not found at {args.data}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    db, model = build(args.data, args.seed, content_metric=not args.plain_features)
    t_build = time.perf_counter() - t0
    Y, contents = build_input(args.data, args.seconds)
    print(
        f"database: {db.n_fragments} fragments ({sum(m.n_frames for m in db.motions)} "
        f"frames), model krr; built and trained in {t_build:.1f} s"
    )
    whole = None
    if "c" in parts:
        whole = build(
            args.data, args.seed, content_metric=not args.plain_features, max_frames=WHOLE_TAKES
        )
        print(
            f"(c) database: {whole[0].n_fragments} whole takes "
            f"({sum(m.n_frames for m in whole[0].motions)} frames), its own model krr"
        )
    print(f"input: {Y.n_frames} frames ({Y.duration:.1f} s at {Y.fps:.0f} fps)")
    runs = {
        "rater": lambda: part_rater(db),
        "model": lambda: part_model(db, model),
        "a": lambda: part_a(db, model, args.seed),
        "b": lambda: part_b(db, model, Y, args.seed),
        "c": lambda: part_c(whole, db, model, args.data),
        "d": lambda: part_d(db, model, Y, contents),
        "speed": lambda: part_speed(db, model, Y, contents, args.repeats, args.target),
    }
    for part in PARTS:
        if part in parts:
            runs[part]()
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
