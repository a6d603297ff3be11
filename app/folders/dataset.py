"""The DATASET folder on disk: reading it, writing it, and generating its blends.

The format (files, columns, the text parsers and the in-memory :class:`Dataset`) is
:mod:`app.style.dataset`; this module is its file side, used by the offline CLI, the
benchmarks and the service's dataset export and import (:mod:`app.services.datasets`).

:func:`read_dataset` reads a folder and cross-checks it (every blend row names existing
fragments, every label names a known item, values lie in [-3, 3]).
:func:`generate_blends` is the folder adapter of blend planning: it groups the fragments by
content (:func:`app.style.dataset.content_clusters`: the same action when fragments.csv
names them, else SSD clusters), plans with :func:`app.style.blend_plan.plan_blends` (the
planner the service calls too; short blends are never planned), and writes each blend to
``blends/<id>.bvh`` and its row to blends.csv.
"""

from __future__ import annotations

import csv
import io
import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from app.motion import bvh
from app.motion.errors import BVHError, SkeletonMismatch
from app.motion.interpolation import blend_motions
from app.style.blend_plan import MIN_BLEND_FRAMES, pairs_within_groups, plan_blends
from app.style.dataset import (
    FRAGMENTS_CSV,
    BlendRow,
    Dataset,
    DatasetError,
    LabelRow,
    content_clusters,
    format_blends_csv,
    format_labels_csv,
    parse_blends_csv,
    parse_labels_csv,
)
from app.style.vocabulary import ALPHA_RANGE

__all__ = [
    "FolderDataset",
    "read_dataset",
    "read_fragment_meta",
    "write_fragment",
    "append_blends",
    "write_labels",
    "generate_blends",
]

log = logging.getLogger(__name__)


@dataclass
class FolderDataset(Dataset):
    """A :class:`app.style.dataset.Dataset` read from the folder ``root``."""

    root: Path = field(kw_only=True)

    def blend_path(self, blend_id: str) -> Path:
        return self.root / "blends" / f"{blend_id}.bvh"

    def load_blend(self, blend_id: str):
        """Parse ``blends/<blend_id>.bvh``."""
        path = self.blend_path(blend_id)
        if not path.is_file():
            raise DatasetError(f"blend {blend_id!r} has no file {path}")
        return bvh.parse(path.read_text())


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise DatasetError(f"{path}: not UTF-8 text ({exc})") from None


def read_dataset(root, *, check_blend_files: bool = False) -> FolderDataset:
    """Read and cross-check a DATASET folder.

    Parameters
    ----------
    root : path-like
    check_blend_files : bool
        Also require ``blends/<id>.bvh`` for every row of blends.csv.

    Raises
    ------
    DatasetError
        Missing folder, a blend row naming a missing fragment, a label for an unknown item,
        a label outside [-3, 3], malformed CSV, a fragment file that is not valid BVH (the
        message names the file).
    """
    root = Path(root)
    frag_dir = root / "fragments"
    if not frag_dir.is_dir():
        raise DatasetError(f"{root}: no fragments/ folder (expected fragments/*.bvh)")
    fragments = {}
    for path in sorted(frag_dir.glob("*.bvh")):
        try:
            fragments[path.stem] = bvh.parse(_read_text(path))
        except BVHError as exc:
            raise DatasetError(f"fragments/{path.name}: {exc}") from None
    if not fragments:
        raise DatasetError(f"{frag_dir}: no .bvh files")
    blends = []
    if (root / "blends.csv").is_file():
        blends = parse_blends_csv(_read_text(root / "blends.csv"))
    for row in blends:
        for side, fid in (("fragment_i", row.fragment_i), ("fragment_j", row.fragment_j)):
            if fid not in fragments:
                raise DatasetError(
                    f"blends.csv: blend {row.blend_id!r} names {side} {fid!r}, "
                    f"but there is no fragments/{fid}.bvh"
                )
        if check_blend_files and not (root / "blends" / f"{row.blend_id}.bvh").is_file():
            raise DatasetError(
                f"blends.csv: blend {row.blend_id!r} has no blends/{row.blend_id}.bvh"
            )
    labels = []
    if (root / "labels.csv").is_file():
        labels = parse_labels_csv(_read_text(root / "labels.csv"))
    known = set(fragments) | {b.blend_id for b in blends}
    for lab in labels:
        if lab.item_id not in known:
            raise DatasetError(
                f"labels.csv: item {lab.item_id!r} is neither a fragment nor a blend "
                "of this dataset"
            )
    return FolderDataset(fragments, blends, labels, root=root)


def read_fragment_meta(root) -> dict[str, dict[str, str]]:
    """``{fragment_id: {"action": ..., "take": ..., "performer": ...}}`` from the optional
    ``fragments.csv``; empty when the folder has none."""
    path = Path(root) / FRAGMENTS_CSV
    if not path.is_file():
        return {}
    rows = csv.DictReader(io.StringIO(_read_text(path)))
    return {r["fragment_id"]: r for r in rows if r.get("fragment_id")}


def write_fragment(root, fragment_id: str, motion) -> Path:
    """Write ``fragments/<id>.bvh``."""
    path = Path(root) / "fragments" / f"{fragment_id}.bvh"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(bvh.dumps(motion))
    return path


def append_blends(root, rows: Sequence[BlendRow]) -> None:
    """Append rows to blends.csv (creating it with its header)."""
    path = Path(root) / "blends.csv"
    new = not path.is_file() or path.stat().st_size == 0
    with path.open("a", encoding="utf-8") as fh:
        fh.write(format_blends_csv(rows, header=new))


def write_labels(root, rows: Sequence[LabelRow]) -> Path:
    """(Re)write labels.csv."""
    path = Path(root) / "labels.csv"
    path.write_text(format_labels_csv(rows))
    return path


def _new_ids(existing: set[str], prefix: str, n: int) -> list[str]:
    """``n`` ids ``<prefix>NNNN`` after the existing ones, skipping any taken."""
    out: list[str] = []
    k = 1
    while f"{prefix}{k:04d}" in existing:
        k += 1
    while len(out) < n:
        bid = f"{prefix}{k:04d}"
        if bid not in existing:
            out.append(bid)
        k += 1
    return out


def generate_blends(
    ds: FolderDataset,
    count: int,
    *,
    alpha_min: float = ALPHA_RANGE[0],
    alpha_max: float = ALPHA_RANGE[1],
    seed: int = 0,
    clusters=None,
    actions: Sequence | None = None,
    n_clusters: int | None = None,
    prefix: str = "blend",
    min_frames: int = MIN_BLEND_FRAMES,
) -> list[BlendRow]:
    """Plan content-matched blends of a dataset's fragments and write them.

    Content groups: ``clusters`` when given; else fragments with an action name
    (``actions``, one per fragment id, default the ``action`` column of fragments.csv)
    pair only with the same action, and those without one by SSD clustering
    (:func:`app.style.dataset.content_clusters`). The candidates are the pairs ``(i, j)``
    of fragments of one group, ``i`` before ``j`` in id order; the plan is
    :func:`app.style.blend_plan.plan_blends` of them and the fragments' lengths (alpha
    uniform in ``[alpha_min, alpha_max]``, rounded to 1e-3; a draw whose blend would have
    fewer than ``min_frames`` frames, or that repeats an earlier one, is replaced by the
    next draw). Each blend is written to ``blends/<id>.bvh`` and its row appended to
    blends.csv; ids continue after existing ``<prefix>NNNN`` rows.

    Raises
    ------
    DatasetError
        No cluster holds two fragments, bad alpha range or count, or no draw gives a
        blend of ``min_frames`` frames.
    SkeletonMismatch
        Two fragments of a pair cannot be blended (message names them).
    """
    if count < 1:
        raise DatasetError(f"count must be >= 1, got {count}")
    if not alpha_min < alpha_max:
        raise DatasetError(f"alpha range must be increasing, got [{alpha_min}, {alpha_max}]")
    ids = ds.fragment_ids
    if clusters is None:
        if actions is None:
            meta = read_fragment_meta(ds.root)
            actions = [meta.get(f, {}).get("action") or None for f in ids]
        clusters = content_clusters([ds.fragments[f] for f in ids], n_clusters, actions)
    clusters = np.asarray(clusters)
    if clusters.shape != (len(ids),):
        raise DatasetError(f"need one cluster per fragment ({len(ids)}), got {clusters.shape}")
    pairs = pairs_within_groups(clusters)
    if not len(pairs):
        raise DatasetError("no content cluster holds two fragments; nothing can be blended")
    frames = np.array([ds.fragments[f].n_frames for f in ids], dtype=np.int64)
    plan = plan_blends(pairs, count, alpha_min, alpha_max, seed=seed, lengths=frames[pairs],
                       min_frames=min_frames)  # fmt: skip
    if not len(plan):
        raise DatasetError(
            f"could not draw a blend of at least {min_frames} frames in {plan.n_short} draws; "
            "fragments are too short or too different in length"
        )
    if len(plan) < count:
        log.warning("planned %d of %d blends (%d draws too short, %d repeated)",
                    len(plan), count, plan.n_short, plan.n_repeated)  # fmt: skip
    (ds.root / "blends").mkdir(parents=True, exist_ok=True)
    rows = []
    for bid, (i, j, alpha) in zip(
        _new_ids({b.blend_id for b in ds.blends}, prefix, len(plan)), plan.items(), strict=True
    ):
        fi, fj = ids[i], ids[j]
        try:
            motion = blend_motions(ds.fragments[fi], ds.fragments[fj], alpha)
        except SkeletonMismatch as exc:
            raise SkeletonMismatch(f"fragments {fi!r} and {fj!r}: {exc}") from None
        ds.blend_path(bid).write_text(bvh.dumps(motion))
        rows.append(BlendRow(bid, fi, fj, alpha))
    append_blends(ds.root, rows)
    ds.blends.extend(rows)
    log.info("wrote %d blends to %s (%d short draws replaced)", len(rows), ds.root / "blends",
             plan.n_short)  # fmt: skip
    return rows
