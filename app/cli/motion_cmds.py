"""``motionstyle blend`` and ``motionstyle match``: stateless commands on BVH files.

``blend A.bvh B.bvh --alpha 0.3 -o out.bvh`` writes the space-time interpolation of two
takes (paper sec. 5) on A's skeleton. ``match FILE.bvh... [--clusters N] [--json out.json]``
computes the all-pairs SSD matrix of the takes' content features (sec. 4), clusters them
into content groups and prints a summary and the groups as a table; the JSON holds
``files`` (the paths as given), ``ssd`` (the matrix), ``clusters`` (lists of paths) and
``labels``, ``medoids``, ``threshold``. Progress goes to stderr; a file that cannot be read
or parsed ends the command with exit code 2 and a message naming the file.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from app.motion import bvh, pose
from app.motion.errors import MotionError
from app.settings import get_settings

__all__ = ["register", "run_blend", "run_match"]


class _Progress:
    """Progress lines on stderr, at most one every ``interval_s`` (plus the last one)."""

    def __init__(self, label: str, *, quiet: bool, interval_s: float = 0.5) -> None:
        self.label = label
        self.quiet = quiet
        self.interval_s = interval_s
        self._last = 0.0
        self._start = time.perf_counter()

    def __call__(self, done: int, total: int) -> None:
        if self.quiet:
            return
        now = time.perf_counter()
        if done < total and now - self._last < self.interval_s:
            return
        self._last = now
        pct = 100.0 * done / total if total else 100.0
        print(
            f"{self.label}: {done}/{total} ({pct:.0f}%, {now - self._start:.1f} s)",
            file=sys.stderr,
            flush=True,
        )


class _FileError(Exception):
    """A named input file could not be read or parsed."""


def _read_motion(path: Path):
    settings = get_settings()
    try:
        size = path.stat().st_size
        if size > settings.max_upload_bytes:
            raise _FileError(
                f"{path}: file is {size} bytes, over the limit of {settings.max_upload_bytes}"
            )
        text = path.read_text(encoding="utf-8", errors="replace")
        return bvh.parse(
            text,
            max_bytes=settings.max_upload_bytes,
            max_frames=settings.max_frames,
            max_joints=settings.max_joints,
            max_frame_joints=settings.max_frame_joints,
            fps_range=(settings.min_fps, settings.max_fps),
        )
    except MotionError as exc:
        raise _FileError(f"{path}: {exc}") from exc
    except OSError as exc:
        raise _FileError(f"{path}: {exc.strerror or exc}") from exc


def _fail(command: str, message: str) -> int:
    print(f"motionstyle {command}: error: {message}", file=sys.stderr)
    return 2


# --------------------------------------------------------------------------- blend


def run_blend(args: argparse.Namespace) -> int:
    from app.motion.interpolation import blend_motions

    try:
        mi = _read_motion(args.a)
        mj = _read_motion(args.b)
    except _FileError as exc:
        return _fail("blend", str(exc))
    try:
        out = blend_motions(mi, mj, args.alpha)
        text = bvh.dumps(out)
    except MotionError as exc:
        return _fail("blend", f"{args.a} + {args.b}: {exc}")
    try:
        args.output.write_text(text, encoding="utf-8")
    except OSError as exc:
        return _fail("blend", f"{args.output}: {exc.strerror or exc}")
    print(
        f"wrote {args.output}: {out.n_frames} frames at {out.fps:g} fps, alpha {args.alpha:g} "
        f"({args.a.name}: {mi.n_frames} frames, {args.b.name}: {mj.n_frames} frames)"
    )
    return 0


# --------------------------------------------------------------------------- match


def _summary_lines(files: list[str], D: np.ndarray, labels: np.ndarray, medoid_idx, thr):
    N = len(files)
    off = D[~np.eye(N, dtype=bool)]
    lines = [
        f"{N} takes, {N * (N - 1) // 2} pairs; SSD (normalised, per frame): "
        f"min {off.min():.4g}, median {np.median(off):.4g}, max {off.max():.4g}",
    ]
    if thr is not None:
        lines.append(f"matching threshold between groups: {thr:.4g}")
    width = max(len("medoid"), *(len(Path(f).name) for f in files))
    lines.append(f"{'group':>5}  {'size':>4}  {'medoid':<{width}}  members")
    for c, m in enumerate(medoid_idx):
        members = [Path(files[i]).name for i in np.flatnonzero(labels == c)]
        lines.append(
            f"{c:>5}  {len(members):>4}  {Path(files[m]).name:<{width}}  " + ", ".join(members)
        )
    return lines


def run_match(args: argparse.Namespace) -> int:
    from app.motion import clustering, dtw

    files = [str(p) for p in args.files]
    if len(files) < 2:
        return _fail("match", "give at least two BVH files")
    if args.clusters is not None and not 1 <= args.clusters <= len(files):
        return _fail("match", f"--clusters must be between 1 and {len(files)}")
    progress = _Progress("reading", quiet=args.quiet)
    motions = []
    for k, p in enumerate(args.files):
        try:
            motions.append(_read_motion(p))
        except _FileError as exc:
            return _fail("match", str(exc))
        progress(k + 1, len(files))
    signature = motions[0].skeleton.signature()
    for p, m in zip(args.files, motions, strict=True):
        if m.skeleton.signature() != signature:
            return _fail("match", f"{p}: skeleton differs from {args.files[0]}")
    poses = [pose.encode(m) for m in motions]
    feats = clustering.matching_features(poses, standardise=not args.raw)
    D = dtw.ssd_matrix(feats, progress=_Progress("SSD pairs", quiet=args.quiet))
    labels = clustering.cluster_by_ssd(D, args.clusters, seed=args.seed)
    medoid_idx = clustering.medoids(D, labels)
    thr = clustering.matching_threshold(D, labels) if len(set(labels.tolist())) > 1 else None
    for line in _summary_lines(files, D, labels, medoid_idx, thr):
        print(line)
    if args.json is not None:
        doc = {
            "files": files,
            "ssd": D.tolist(),
            "clusters": [
                [files[i] for i in np.flatnonzero(labels == c)] for c in range(len(medoid_idx))
            ],
            "labels": labels.tolist(),
            "medoids": [files[i] for i in medoid_idx],
            "threshold": thr,
            "features": "raw" if args.raw else "standardised",
        }
        try:
            args.json.write_text(json.dumps(doc, indent=1), encoding="utf-8")
        except OSError as exc:
            return _fail("match", f"{args.json}: {exc.strerror or exc}")
    return 0


# --------------------------------------------------------------------------- registration


def register(subparsers: argparse._SubParsersAction) -> None:
    blend = subparsers.add_parser(
        "blend",
        help="space-time interpolate two BVH takes (paper sec. 5)",
        description=(
            "Align A and B by dynamic time warping on their joint rotations and write the "
            "space-time interpolation with weight ALPHA on B (0 gives A, 1 gives B; "
            "[-0.25, 1.25] extrapolates) on A's skeleton and frame rate."
        ),
    )
    blend.add_argument("a", metavar="A.bvh", type=Path)
    blend.add_argument("b", metavar="B.bvh", type=Path)
    blend.add_argument("--alpha", type=float, required=True, help="interpolation weight")
    blend.add_argument("-o", "--output", type=Path, required=True, metavar="OUT.bvh")
    blend.set_defaults(func=run_blend)

    match = subparsers.add_parser(
        "match",
        help="SSD matrix and content groups of BVH takes (paper sec. 4)",
        description=(
            "Compute the all-pairs SSD (eq. 3-5) of the takes' content features, cluster "
            "them into content groups and print the groups; optionally write JSON."
        ),
    )
    match.add_argument("files", metavar="FILE.bvh", type=Path, nargs="+")
    match.add_argument(
        "--clusters", type=int, metavar="N", help="number of groups (default: automatic)"
    )
    match.add_argument("--json", type=Path, metavar="OUT.json", help="write the result as JSON")
    match.add_argument("--seed", type=int, default=0, help="k-medoids seed (default 0)")
    match.add_argument(
        "--raw",
        action="store_true",
        help="compare joint rotations as they are (no per-take mean/RMS standardisation)",
    )
    match.add_argument("--quiet", action="store_true", help="no progress on stderr")
    match.set_defaults(func=run_match)
