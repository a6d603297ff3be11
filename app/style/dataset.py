"""The DATASET folder of the offline research workflow (the service imports/exports it too).

::

    DATASET/
      fragments/*.bvh   # seed fragments; file stem = fragment id
      blends/*.bvh      # generated blends; file stem = blend id
      blends.csv        # blend_id,fragment_i,fragment_j,alpha
      labels.csv        # item_id,flow,weight,time[,annotator]  (item = fragment or blend id)
      fragments.csv     # optional: fragment_id,action,take,performer (the service writes it)

Text parsers (:func:`parse_blends_csv`, :func:`parse_labels_csv`) take text and name the
offending line in their errors; :func:`read_dataset` reads a folder and cross-checks it
(every blend row names existing fragments, every label names a known item, values lie in
[-3, 3]). :func:`training_arrays` turns a dataset into the plain arrays the models use;
:func:`generate_blends` draws random content-matched pairs (the same action when
fragments.csv names them) and writes their space-time blends.
"""

from __future__ import annotations

import csv
import io
import logging
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from app.motion.errors import MotionError

__all__ = [
    "EFFORT_LIMIT",
    "BLENDS_HEADER",
    "LABELS_HEADER",
    "FRAGMENTS_CSV",
    "FRAGMENTS_HEADER",
    "DatasetError",
    "BlendRow",
    "LabelRow",
    "Dataset",
    "TrainingArrays",
    "parse_blends_csv",
    "format_blends_csv",
    "parse_labels_csv",
    "format_labels_csv",
    "read_dataset",
    "read_fragment_meta",
    "write_fragment",
    "append_blends",
    "write_labels",
    "content_sequences",
    "training_arrays",
    "content_clusters",
    "generate_blends",
]

log = logging.getLogger(__name__)

EFFORT_LIMIT = 3.0
BLENDS_HEADER = ("blend_id", "fragment_i", "fragment_j", "alpha")
LABELS_HEADER = ("item_id", "flow", "weight", "time", "annotator")
FRAGMENTS_CSV = "fragments.csv"
FRAGMENTS_HEADER = ("fragment_id", "action", "take", "performer")
FACTORS = ("flow", "weight", "time")


class DatasetError(MotionError):
    """A DATASET folder or one of its CSV files is malformed or inconsistent."""


@dataclass(frozen=True)
class BlendRow:
    """One row of blends.csv: blend ``blend_id`` is X^alpha of fragments i and j."""

    blend_id: str
    fragment_i: str
    fragment_j: str
    alpha: float


@dataclass(frozen=True)
class LabelRow:
    """One row of labels.csv (Effort in [-3, 3]); ``annotator`` may be empty.

    ``repeat`` marks a test-retest rating: the annotator rating an item a second time (the
    optional ``repeat`` column, 1). Repeats are left out of training and used only for the
    noise floor of the evaluation report.
    """

    item_id: str
    flow: float
    weight: float
    time: float
    annotator: str = ""
    repeat: bool = False

    @property
    def effort(self) -> np.ndarray:
        return np.array([self.flow, self.weight, self.time])


def _reader(text: str, name: str, required: Sequence[str]) -> tuple[list[str], Iterable]:
    rows = csv.reader(io.StringIO(text.lstrip("\ufeff")))
    header = next(rows, None)
    if header is None:
        raise DatasetError(f"{name}: empty file, expected the header {','.join(required)}")
    header = [h.strip().lower() for h in header]
    missing = [c for c in required if c not in header]
    if missing:
        raise DatasetError(
            f"{name} line 1: missing column(s) {', '.join(missing)}; "
            f"expected {','.join(required)}, got {','.join(header)}"
        )
    return header, rows


def _number(value: str, what: str, where: str) -> float:
    try:
        x = float(value)
    except ValueError:
        raise DatasetError(f"{where}: {what} {value!r} is not a number") from None
    if not np.isfinite(x):
        raise DatasetError(f"{where}: {what} must be finite, got {value!r}")
    return x


def parse_blends_csv(text: str, *, name: str = "blends.csv") -> list[BlendRow]:
    """Rows of blends.csv; raises :class:`DatasetError` naming the line on bad input."""
    header, rows = _reader(text, name, BLENDS_HEADER)
    col = {h: k for k, h in enumerate(header)}
    out: list[BlendRow] = []
    seen: dict[str, int] = {}
    for n, row in enumerate(rows, start=2):
        if not row or all(not c.strip() for c in row):
            continue
        where = f"{name} line {n}"
        if len(row) < len(header):
            raise DatasetError(f"{where}: expected {len(header)} fields, got {len(row)}")
        bid = row[col["blend_id"]].strip()
        fi = row[col["fragment_i"]].strip()
        fj = row[col["fragment_j"]].strip()
        if not bid or not fi or not fj:
            raise DatasetError(f"{where}: blend_id, fragment_i and fragment_j must be non-empty")
        if bid in seen:
            raise DatasetError(f"{where}: blend {bid!r} already defined on line {seen[bid]}")
        seen[bid] = n
        alpha = _number(row[col["alpha"]].strip(), "alpha", where)
        out.append(BlendRow(bid, fi, fj, alpha))
    return out


def format_blends_csv(rows: Iterable[BlendRow], *, header: bool = True) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    if header:
        w.writerow(BLENDS_HEADER)
    for r in rows:
        w.writerow([r.blend_id, r.fragment_i, r.fragment_j, repr(float(r.alpha))])
    return buf.getvalue()


def parse_labels_csv(text: str, *, name: str = "labels.csv") -> list[LabelRow]:
    """Rows of labels.csv; every Effort value must lie in [-3, 3]."""
    header, rows = _reader(text, name, LABELS_HEADER[:4])
    col = {h: k for k, h in enumerate(header)}
    out: list[LabelRow] = []
    seen: dict[tuple[str, str], int] = {}
    for n, row in enumerate(rows, start=2):
        if not row or all(not c.strip() for c in row):
            continue
        where = f"{name} line {n}"
        if len(row) < 4:
            raise DatasetError(f"{where}: expected at least 4 fields, got {len(row)}")
        item = row[col["item_id"]].strip()
        if not item:
            raise DatasetError(f"{where}: item_id must be non-empty")
        vals = []
        for f in FACTORS:
            x = _number(row[col[f]].strip(), f, where)
            if not -EFFORT_LIMIT <= x <= EFFORT_LIMIT:
                raise DatasetError(f"{where}: {f} = {x:g} is outside [-3, 3]")
            vals.append(x)
        ann = (
            row[col["annotator"]].strip()
            if "annotator" in col and col["annotator"] < len(row)
            else ""
        )
        flag = row[col["repeat"]].strip() if "repeat" in col and col["repeat"] < len(row) else ""
        if flag not in ("", "0", "1"):
            raise DatasetError(f"{where}: repeat must be 0, 1 or empty, got {flag!r}")
        repeat = flag == "1"
        if repeat and not ann:
            raise DatasetError(f"{where}: a repeat needs the annotator who rated the item before")
        key = (item, ann, repeat)
        if key in seen:
            who = f" by annotator {ann!r}" if ann else ""
            what = "already rated again" if repeat else "already labelled"
            raise DatasetError(f"{where}: item {item!r}{who} {what} on line {seen[key]}")
        seen[key] = n
        out.append(LabelRow(item, *vals, annotator=ann, repeat=repeat))
    return out


def format_labels_csv(rows: Iterable[LabelRow]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    rows = list(rows)
    repeats = any(r.repeat for r in rows)  # the optional column only when it is needed
    w.writerow(LABELS_HEADER + (("repeat",) if repeats else ()))
    for r in rows:
        cells = [r.item_id, f"{r.flow:.4f}", f"{r.weight:.4f}", f"{r.time:.4f}", r.annotator]
        w.writerow(cells + ([int(r.repeat)] if repeats else []))
    return buf.getvalue()


@dataclass
class Dataset:
    """A DATASET folder in memory.

    Attributes
    ----------
    root : Path
    fragments : dict[str, Motion]
        Seed fragments by id (file stem), sorted by id.
    blends : list[BlendRow]
        Rows of blends.csv, in file order.
    labels : list[LabelRow]
        Rows of labels.csv, in file order (several annotators may label one item).
    """

    root: Path
    fragments: dict
    blends: list[BlendRow] = field(default_factory=list)
    labels: list[LabelRow] = field(default_factory=list)

    @property
    def fragment_ids(self) -> list[str]:
        return list(self.fragments)

    def blend_path(self, blend_id: str) -> Path:
        return self.root / "blends" / f"{blend_id}.bvh"

    def load_blend(self, blend_id: str):
        """Parse ``blends/<blend_id>.bvh``."""
        from app.motion import bvh

        path = self.blend_path(blend_id)
        if not path.is_file():
            raise DatasetError(f"blend {blend_id!r} has no file {path}")
        return bvh.parse(path.read_text())


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise DatasetError(f"{path}: not UTF-8 text ({exc})") from None


def read_dataset(root, *, check_blend_files: bool = False) -> Dataset:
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
        a label outside [-3, 3], malformed CSV.
    BVHError
        A fragment file that is not valid BVH (the message names the file).
    """
    from app.motion import bvh
    from app.motion.errors import BVHError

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
    return Dataset(root, fragments, blends, labels)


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
    from app.motion import bvh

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


def content_sequences(motions: Sequence) -> list[np.ndarray]:
    """Content features (F, 3J) of motions: joint exponential maps of their pose arrays."""
    from app.motion import pose

    return [pose.content_features(pose.encode(m)) for m in motions]


@dataclass(frozen=True)
class TrainingArrays:
    """Plain arrays for the style models, built from a dataset.

    Attributes
    ----------
    Z : (n, 2k + 7) z vectors of the labelled blends
    E : (n, 3) their Effort (mean over annotators, after calibration if any)
    label_ids : list[str]
        Blend ids of the rows of Z.
    fragment_ids : list[str]
        Ids of the seed fragments (rows of C and E_seed).
    C : (N, k) PCA coefficients of the seed fragments
    E_seed : (N, 3) Effort of the seed fragments (NaN where unlabelled)
    pairs : (n, 2) int indices into fragment_ids
    alpha : (n,) float
    basis : ContentBasis
    """

    Z: np.ndarray
    E: np.ndarray
    label_ids: list
    fragment_ids: list
    C: np.ndarray
    E_seed: np.ndarray
    pairs: np.ndarray
    alpha: np.ndarray
    basis: object


def training_arrays(
    ds: Dataset,
    *,
    n_components: int = 3,
    n_frames: int = 32,
    calibrate_experts: bool = False,
) -> TrainingArrays:
    """z vectors and Effort of the labelled blends of a dataset.

    The PCA basis is fitted on all seed fragments (it uses no labels). Several labels of one
    item are combined with :func:`app.style.experts.combine_labels` (repeats left out).

    Raises
    ------
    DatasetError
        A labelled blend whose source fragment has no label (its e_i is needed), or no
        labelled blends at all.
    """
    from app.style.experts import combine_labels
    from app.style.features import build_z, fit_content_basis

    ids = ds.fragment_ids
    index = {f: k for k, f in enumerate(ids)}
    seqs = content_sequences([ds.fragments[f] for f in ids])
    basis = fit_content_basis(seqs, min(n_components, len(ids)), n_frames)
    C = basis.transform(seqs)
    first = [lab for lab in ds.labels if not lab.repeat]  # test-retest repeats left out
    items, E_items, _ = combine_labels(
        [lab.item_id for lab in first],
        [lab.annotator for lab in first],
        np.array([lab.effort for lab in first]).reshape(-1, 3),
        calibrate=calibrate_experts,
    )
    effort = dict(zip(items, E_items, strict=True))
    E_seed = np.full((len(ids), 3), np.nan)
    for f, k in index.items():
        if f in effort:
            E_seed[k] = effort[f]
    rows = [b for b in ds.blends if b.blend_id in effort]
    if not rows:
        raise DatasetError("no labelled blends: label some blends in labels.csv first")
    for b in rows:
        for fid in (b.fragment_i, b.fragment_j):
            if fid not in effort:
                raise DatasetError(
                    f"blend {b.blend_id!r} is labelled but its fragment {fid!r} is not; "
                    "z needs the Effort of both source fragments"
                )
    pairs = np.array([[index[b.fragment_i], index[b.fragment_j]] for b in rows], dtype=np.int64)
    alpha = np.array([b.alpha for b in rows])
    E_fill = np.nan_to_num(E_seed)
    Z = build_z(C, E_fill, pairs, alpha)
    E = np.array([effort[b.blend_id] for b in rows])
    return TrainingArrays(Z, E, [b.blend_id for b in rows], ids, C, E_seed, pairs, alpha, basis)


def content_clusters(
    motions: Sequence, n_clusters: int | None = None, actions: Sequence | None = None
) -> np.ndarray:
    """Content group of each motion (sec. 4), (N,) int.

    With ``actions`` (one name or None per motion), named motions are grouped by their
    name and only the unnamed ones are clustered
    (:func:`app.motion.clustering.content_groups`). Clustering uses the SSD criterion on
    :func:`app.motion.clustering.matching_features` (shared joint charts, each fragment
    standardised) and :func:`app.motion.clustering.cluster_by_ssd`.
    """
    from app.motion import pose
    from app.motion.clustering import content_groups, is_named, matching_features
    from app.motion.dtw import ssd_matrix

    names = [None] * len(motions) if actions is None else list(actions)
    if len(names) != len(motions):
        raise DatasetError(f"need one action per fragment ({len(motions)}), got {len(names)}")
    unnamed = [m for m, a in zip(motions, names, strict=True) if not is_named(a)]
    D = None
    if len(unnamed) > 1:
        D = ssd_matrix(matching_features([pose.encode(m) for m in unnamed]))
    return content_groups(names, D, n_clusters=n_clusters)


def generate_blends(
    ds: Dataset,
    count: int,
    *,
    alpha_min: float = -0.25,
    alpha_max: float = 1.25,
    seed: int = 0,
    clusters=None,
    actions: Sequence | None = None,
    n_clusters: int | None = None,
    prefix: str = "blend",
    min_frames: int = 8,
    max_attempts: int = 20,
) -> list[BlendRow]:
    """Draw random content-matched pairs and write their space-time blends.

    Pairs (i, j), i != j, are drawn uniformly among fragments of the same content group:
    ``clusters`` when given; else fragments with an action name (``actions``, one per
    fragment id, default the ``action`` column of fragments.csv) pair only with the same
    action, and those without one by SSD clustering (:func:`content_clusters`); alpha
    uniformly in
    [alpha_min, alpha_max]. Each blend is written to ``blends/<id>.bvh`` and its row
    appended to blends.csv; ids continue after existing ``<prefix>NNNN`` rows.

    Extrapolating two fragments of very different lengths can give a blend of only a few
    frames (``T_alpha = (1 - alpha) T_i + alpha T_j``); a draw shorter than ``min_frames``
    is discarded and redrawn (at most ``max_attempts`` times per blend).

    Raises
    ------
    DatasetError
        No cluster holds two fragments, bad alpha range or count.
    SkeletonMismatch
        Two fragments of a pair cannot be blended (message names them).
    """
    from app.motion import bvh
    from app.motion.errors import SkeletonMismatch
    from app.motion.interpolation import blend_motions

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
    groups = [np.flatnonzero(clusters == c) for c in np.unique(clusters)]
    groups = [g for g in groups if len(g) >= 2]
    if not groups:
        raise DatasetError("no content cluster holds two fragments; nothing can be blended")
    candidates = np.array([(i, j) for g in groups for i in g for j in g if i != j])
    rng = np.random.default_rng(seed)
    existing = {b.blend_id for b in ds.blends}
    start = 1
    while f"{prefix}{start:04d}" in existing:
        start += 1
    (ds.root / "blends").mkdir(parents=True, exist_ok=True)
    rows = []
    for n in range(count):
        bid = f"{prefix}{start + n:04d}"
        while bid in existing:
            start += 1
            bid = f"{prefix}{start + n:04d}"
        for _attempt in range(max_attempts):
            i, j = candidates[rng.integers(len(candidates))]
            alpha = float(rng.uniform(alpha_min, alpha_max))
            fi, fj = ids[i], ids[j]
            try:
                motion = blend_motions(ds.fragments[fi], ds.fragments[fj], alpha)
            except SkeletonMismatch as exc:
                raise SkeletonMismatch(f"fragments {fi!r} and {fj!r}: {exc}") from None
            if motion.n_frames >= min_frames:
                break
            log.info("discarding %s/%s at alpha %.3f: %d frames", fi, fj, alpha, motion.n_frames)
        else:
            raise DatasetError(
                f"could not draw a blend of at least {min_frames} frames in {max_attempts} "
                "attempts; fragments are too short or too different in length"
            )
        ds.blend_path(bid).write_text(bvh.dumps(motion))
        rows.append(BlendRow(bid, fi, fj, alpha))
        existing.add(bid)
    append_blends(ds.root, rows)
    ds.blends.extend(rows)
    log.info("wrote %d blends to %s", len(rows), ds.root / "blends")
    return rows
