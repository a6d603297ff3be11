"""The DATASET folder format of the offline research workflow, as text and arrays.

::

    DATASET/
      fragments/*.bvh   # seed fragments; file stem = fragment id
      blends/*.bvh      # generated blends; file stem = blend id
      blends.csv        # blend_id,fragment_i,fragment_j,alpha
      labels.csv        # item_id,flow,weight,time[,annotator]  (item = fragment or blend id)
      fragments.csv     # optional: fragment_id,action,take,performer (the service writes it)

Text parsers (:func:`parse_blends_csv`, :func:`parse_labels_csv`) take text and name the
offending line in their errors; the formatters give text back. A :class:`Dataset` is the
folder in memory; :func:`training_arrays` turns it into the plain arrays the models use and
:func:`content_clusters` groups its fragments by content. Reading and writing the folder,
and generating its blends (planned by :func:`app.style.blend_plan.plan_blends`), is the
folder adapter's work: :mod:`app.folders.dataset`.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from app.motion.errors import MotionError
from app.style.vocabulary import EFFORT_RANGE, FACTORS

__all__ = [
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
    "content_sequences",
    "training_arrays",
    "content_clusters",
]

BLENDS_HEADER = ("blend_id", "fragment_i", "fragment_j", "alpha")
LABELS_HEADER = ("item_id", "flow", "weight", "time", "annotator")
FRAGMENTS_CSV = "fragments.csv"
FRAGMENTS_HEADER = ("fragment_id", "action", "take", "performer")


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
            if not EFFORT_RANGE[0] <= x <= EFFORT_RANGE[1]:
                raise DatasetError(
                    f"{where}: {f} = {x:g} is outside [{EFFORT_RANGE[0]:g}, {EFFORT_RANGE[1]:g}]"
                )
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
    fragments : dict[str, Motion]
        Seed fragments by id (file stem), sorted by id.
    blends : list[BlendRow]
        Rows of blends.csv, in file order.
    labels : list[LabelRow]
        Rows of labels.csv, in file order (several annotators may label one item).
    """

    fragments: dict
    blends: list[BlendRow] = field(default_factory=list)
    labels: list[LabelRow] = field(default_factory=list)

    @property
    def fragment_ids(self) -> list[str]:
        return list(self.fragments)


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
