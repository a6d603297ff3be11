"""Dataset export / import as a zip of the DATASET folder format (:mod:`app.style.dataset`).

::

    fragments/f<id>.bvh     every fragment (its frames of the take)
    blends/b<id>.bvh        every blend
    blends.csv              blend_id,fragment_i,fragment_j,alpha
    labels.csv              item_id,flow,weight,time,annotator
    fragments.csv           fragment_id,action,take,performer (extra; optional on import)

Item ids are ``f<id>`` / ``b<id>`` so fragments and blends never collide. ``annotator`` is the
expert's user name; machine estimates carry the reserved annotator ``@estimate``; hidden
test-retest repeats are not exported. The offline CLI reads the same folder.

Import runs as a job (``datasets.import``): :func:`enqueue_import` checks what needs no
unpacking (a zip, file count, size, layout), keeps the upload for the job and queues it;
:func:`run_import` reads the zip into this database in one transaction: each fragment
becomes a take of its own (``whole`` fragment), blends keep their alpha and stored motion
(``method = "imported"``), labels keep their values and annotators (unknown annotators are
created as expert accounts without a usable token; an admin rotates it to hand it out);
items the zip gives no ``@estimate`` label get a machine estimate computed here.
Anything malformed raises :class:`InvalidInput` naming the file and line; nothing is written.
"""

from __future__ import annotations

import csv
import io
import logging
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path, PurePosixPath
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.errors import Conflict, InvalidInput, NotFound, PayloadTooLarge
from app.folders import dataset as folder
from app.motion import bvh, quality
from app.motion.errors import MotionError
from app.schemas.dataset import DatasetImportResult
from app.schemas.tasks import EmptyPayload
from app.services.blends import json_ready
from app.services.estimates import store_motion_estimates
from app.services.job_types import TaskContext
from app.services.job_uploads import attach_upload, discard_upload, read_upload
from app.services.jobs import enqueue_job, get_job, scoped_key
from app.services.matching import UNNAMED_ACTION
from app.services.motion_views import load_item_motion
from app.services.skeletons import motion_to_npz
from app.services.takes import add_take_from_motion
from app.style import dataset as dataset_format
from app.style.vocabulary import ALPHA_RANGE
from app.tables import Blend, DatasetExport, Fragment, Job, Label, Take, User, item_key

__all__ = [
    "ESTIMATE_ANNOTATOR",
    "EXPORT_TASK",
    "MAX_FILES",
    "IMPORT_TASK",
    "enqueue_export",
    "enqueue_import",
    "export_dataset",
    "get_export_download",
    "import_dataset",
    "run_export",
    "run_import",
]
EXPORT_TASK = "datasets.export"
IMPORT_TASK = "datasets.import"
IMPORT_PRIORITY = 3
EXPORT_FILENAME = "motionstyle-dataset.zip"

logger = logging.getLogger(__name__)

ESTIMATE_ANNOTATOR = "@estimate"
MAX_FILES = 20_000
#: Uncompressed size allowed per byte of the upload limit (BVH text compresses ~5-10 x).
MAX_EXPANSION = 20


def _write_folder(session: Session, root: Path) -> dict[str, int]:
    frags = list(session.scalars(select(Fragment).order_by(Fragment.id)))
    (root / "fragments").mkdir(parents=True)
    meta = io.StringIO()
    w = csv.writer(meta, lineterminator="\n")
    w.writerow(dataset_format.FRAGMENTS_HEADER)
    takes = {t.id: t for t in session.scalars(select(Take).where(
        Take.id.in_({f.take_id for f in frags})))}
    for f in frags:
        folder.write_fragment(root, f"f{f.id}", load_item_motion(session, "fragment", f.id))
        take = takes[f.take_id]
        w.writerow([f"f{f.id}", f.action, take.name, take.performer])
    (root / dataset_format.FRAGMENTS_CSV).write_text(meta.getvalue(), encoding="utf-8")
    blends = list(session.scalars(select(Blend).order_by(Blend.id)))
    (root / "blends").mkdir()
    for b in blends:
        text = bvh.dumps(load_item_motion(session, "blend", b.id))
        (root / "blends" / f"b{b.id}.bvh").write_text(text, encoding="utf-8")
    folder.append_blends(root, [
        dataset_format.BlendRow(f"b{b.id}", f"f{b.fragment_i_id}", f"f{b.fragment_j_id}", b.alpha)
        for b in blends
    ])
    names = {u.id: u.name for u in session.scalars(select(User))}
    rows = []
    for lab in session.scalars(
        select(Label).where(Label.is_repeat.is_(False)).order_by(Label.id)
    ):
        item = f"f{lab.fragment_id}" if lab.fragment_id is not None else f"b{lab.blend_id}"
        who = ESTIMATE_ANNOTATOR if lab.source == "estimate" else names.get(lab.annotator_id, "")
        rows.append(dataset_format.LabelRow(item, lab.flow, lab.weight, lab.time, annotator=who))
    folder.write_labels(root, rows)
    return {"fragments": len(frags), "blends": len(blends), "labels": len(rows)}


def enqueue_export(
    session: Session, *, created_by_id: int | None, idempotency_key: str | None = None
) -> Job:
    """Queue a ``datasets.export`` job (committed); its zip is downloaded when it is done."""
    key = scoped_key(EXPORT_TASK, created_by_id, idempotency_key)
    job = enqueue_job(
        session, EXPORT_TASK, EmptyPayload(), idempotency_key=key, created_by_id=created_by_id
    )
    session.commit()
    return job


def run_export(ctx: TaskContext, payload: EmptyPayload) -> dict[str, Any]:
    """Task ``datasets.export``: write the zip into ``dataset_exports`` (a re-run of the job
    overwrites its row)."""
    session = ctx.session
    data, counts = export_dataset(session)
    row = session.scalar(select(DatasetExport).where(DatasetExport.job_id == ctx.job_id))
    if row is None:
        row = DatasetExport(job_id=ctx.job_id)
        session.add(row)
    row.data, row.counts = data, counts
    session.flush()
    return {"export_id": row.id, "bytes": len(data), **counts}


def get_export_download(session: Session, job_id: int) -> tuple[str, bytes]:
    """``(file name, zip bytes)`` of the export job ``job_id``; :class:`NotFound` when it is
    not an export job, :class:`Conflict` until it has succeeded."""
    try:
        job = get_job(session, job_id)
    except NotFound:
        job = None
    if job is None or job.kind != EXPORT_TASK:
        raise NotFound(f"job {job_id} is not a dataset export")
    data = session.scalar(select(DatasetExport.data).where(DatasetExport.job_id == job_id))
    if job.status != "succeeded" or data is None:
        raise Conflict(
            f"the export job {job_id} is {job.status}; download it when it has succeeded",
            code="export_not_ready",
        )
    return EXPORT_FILENAME, data


def export_dataset(session: Session) -> tuple[bytes, dict[str, int]]:
    """The whole corpus as zip bytes, and the counts written."""
    with tempfile.TemporaryDirectory(prefix="motionstyle-export-") as tmp:
        root = Path(tmp)
        counts = _write_folder(session, root)
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            for path in sorted(root.rglob("*")):
                if path.is_file():
                    zf.write(path, path.relative_to(root).as_posix())
    return buf.getvalue(), counts


def _allowed(name: str) -> bool:
    p = PurePosixPath(name)
    if p.is_absolute() or ".." in p.parts or "\\" in name:
        return False
    if len(p.parts) == 1:
        return p.suffix == ".csv"
    return len(p.parts) == 2 and p.parts[0] in ("fragments", "blends") and p.suffix == ".bvh"


def _open_zip(data: bytes) -> zipfile.ZipFile:
    try:
        return zipfile.ZipFile(io.BytesIO(data))
    except zipfile.BadZipFile as exc:
        raise InvalidInput(f"the upload is not a zip file ({exc})") from None


def _members(zf: zipfile.ZipFile, max_bytes: int) -> list[tuple[zipfile.ZipInfo, str]]:
    """The zip's files with their names in the folder layout; refuses (nothing read yet) too
    many files, too many bytes, unsafe paths and files outside the layout."""
    members = [m for m in zf.infolist() if not m.is_dir()]
    if len(members) > MAX_FILES:
        raise InvalidInput(f"the zip holds {len(members)} files; the limit is {MAX_FILES}")
    total = sum(m.file_size for m in members)
    if total > max_bytes:
        raise PayloadTooLarge(f"the zip expands to {total} bytes; the limit is {max_bytes} bytes")
    names = [m.filename for m in members]
    for n in names:
        p = PurePosixPath(n)
        if p.is_absolute() or ".." in p.parts or "\\" in n:
            raise InvalidInput(f"unsafe path {n!r} in the zip")
    # a folder zipped with its top directory: strip a common first component
    prefix = ""
    firsts = {PurePosixPath(n).parts[0] for n in names if PurePosixPath(n).parts}
    if len(firsts) == 1 and not any(_allowed(n) for n in names):
        prefix = next(iter(firsts)) + "/"
    out = []
    for m in members:
        name = m.filename[len(prefix):] if m.filename.startswith(prefix) else m.filename
        if not _allowed(name):
            raise InvalidInput(
                f"unexpected file {m.filename!r} in the zip; expected fragments/*.bvh, "
                "blends/*.bvh and *.csv"
            )
        out.append((m, name))
    return out


def _extract(data: bytes, root: Path, max_bytes: int) -> None:
    with _open_zip(data) as zf:
        for m, name in _members(zf, max_bytes):
            target = root / name
            target.parent.mkdir(parents=True, exist_ok=True)
            with zf.open(m) as src:
                chunk = src.read(max_bytes + 1)
            if len(chunk) > m.file_size:  # the header lied about the size
                raise InvalidInput(f"zip member {m.filename!r} is larger than it declares")
            target.write_bytes(chunk)


def _annotators(session: Session, names: set[str]) -> dict[str, int]:
    out = {}
    for name in sorted(names):
        user = session.scalar(select(User).where(User.name == name))
        if user is None:
            user = User(name=name, role="expert")  # no token: an imported annotator
            session.add(user)
            session.flush()
        out[name] = user.id
    return out


def enqueue_import(
    session: Session,
    data: bytes,
    *,
    created_by_id: int | None,
    max_bytes: int,
    idempotency_key: str | None = None,
) -> Job:
    """Queue a ``datasets.import`` job for the zip ``data`` (committed) after the checks that
    need no unpacking (a zip, its file count and size, its layout: :class:`InvalidInput` or
    :class:`PayloadTooLarge`, nothing stored). The job's result holds the counts."""
    with _open_zip(data) as zf:
        _members(zf, max_bytes * MAX_EXPANSION)
    key = scoped_key(IMPORT_TASK, created_by_id, idempotency_key)
    job = enqueue_job(
        session, IMPORT_TASK, EmptyPayload(), idempotency_key=key, created_by_id=created_by_id,
        priority=IMPORT_PRIORITY,
    )
    if job.status == "queued" and read_upload(session, job.id) is None:  # a new job
        attach_upload(session, job.id, data)
    session.commit()
    return job


def run_import(ctx: TaskContext, payload: EmptyPayload) -> dict[str, int]:
    """Task ``datasets.import``: import the job's uploaded zip (committed with the job's
    completion, so a failed or cancelled import writes nothing); the upload is then dropped."""
    data = read_upload(ctx.session, ctx.job_id)
    if data is None:
        raise NotFound(f"job {ctx.job_id} has no uploaded dataset (already imported?)")
    counts = _import(
        ctx.session, data, created_by_id=ctx.created_by_id,
        max_bytes=ctx.settings.max_upload_bytes, progress=ctx.progress,
    )
    discard_upload(ctx.session, ctx.job_id)
    return DatasetImportResult(**counts).model_dump()


def import_dataset(
    session: Session, data: bytes, *, created_by_id: int, max_bytes: int
) -> dict[str, int]:
    """Import a dataset zip now (commits once); returns ``{"fragments", "blends", "labels"}``.

    ``POST /dataset/import`` queues :func:`run_import` instead (:func:`enqueue_import`).
    """
    counts = _import(session, data, created_by_id=created_by_id, max_bytes=max_bytes)
    session.commit()
    return counts


def _import(
    session: Session,
    data: bytes,
    *,
    created_by_id: int | None,
    max_bytes: int,
    progress: Callable[[float, str], Any] | None = None,
) -> dict[str, int]:
    """Read, check and store a dataset zip (flushes, does not commit)."""
    step = progress or (lambda fraction, message: None)
    step(0.02, "reading the zip")
    ds, blend_motions, meta = _read_zip(data, max_bytes)
    _check_blends(ds, blend_motions)
    # compute before writing (quality of every blend), then insert everything
    step(0.3, f"checking {len(ds.blends)} blends of {len(ds.fragments)} fragments")
    blend_quality = _blend_quality(ds, blend_motions)
    step(0.6, f"storing {len(ds.fragments)} fragments, {len(ds.blends)} blends, "
         f"{len(ds.labels)} labels")
    frag_ids = _store_fragments(session, ds, meta, created_by_id)
    blend_ids = _store_blends(session, ds, blend_motions, blend_quality, frag_ids)
    _store_labels(session, ds, frag_ids, blend_ids, created_by_id)
    # every item without an imported estimate gets one (fitted on the expert labels so far)
    imported = {lab.item_id for lab in ds.labels if lab.annotator == ESTIMATE_ANNOTATOR}
    missing = [
        (kind, ids[name], motions[name])
        for kind, ids, motions in (
            ("fragment", frag_ids, ds.fragments), ("blend", blend_ids, blend_motions)
        )
        for name in ids if name not in imported
    ]
    store_motion_estimates(
        session, [(kind, number) for kind, number, _ in missing], [m for _, _, m in missing]
    )
    session.flush()
    counts = {"fragments": len(frag_ids), "blends": len(blend_ids), "labels": len(ds.labels)}
    logger.info("dataset imported: %s", counts)
    return counts


def _read_zip(data: bytes, max_bytes: int):
    """The zip's dataset folder, its blends' motions and the fragments' metadata; a
    malformed file is :class:`InvalidInput` naming it (paths relative to the zip)."""
    with tempfile.TemporaryDirectory(prefix="motionstyle-import-") as tmp:
        root = Path(tmp)
        _extract(data, root, max_bytes * MAX_EXPANSION)
        try:
            ds = folder.read_dataset(root, check_blend_files=True)
            blend_motions = {b.blend_id: ds.load_blend(b.blend_id) for b in ds.blends}
            meta = folder.read_fragment_meta(root)
        except (MotionError, UnicodeDecodeError, csv.Error) as exc:
            message = str(exc).replace(f"{root}/", "").replace(str(root), "the zip")
            raise InvalidInput(f"dataset: {message}") from None
    return ds, blend_motions, meta


def _check_blends(ds, blend_motions) -> None:
    """Every blend's alpha in range, its fragments on one skeleton, its motion on it too."""
    for row in ds.blends:
        if not ALPHA_RANGE[0] <= row.alpha <= ALPHA_RANGE[1]:
            raise InvalidInput(
                f"blends.csv: blend {row.blend_id!r} has alpha {row.alpha:g}, outside "
                f"[{ALPHA_RANGE[0]}, {ALPHA_RANGE[1]}]"
            )
        sig_i = ds.fragments[row.fragment_i].skeleton.signature()
        if sig_i != ds.fragments[row.fragment_j].skeleton.signature():
            raise InvalidInput(
                f"blends.csv: blend {row.blend_id!r} joins fragments on different skeletons"
            )
        if blend_motions[row.blend_id].skeleton.signature() != sig_i:
            raise InvalidInput(
                f"blends/{row.blend_id}.bvh is not on the skeleton of its fragments"
            )


def _blend_quality(ds, blend_motions) -> dict[str, tuple[dict, bool, list]]:
    """Each blend's quality report, and whether (and why) it is flagged against its seeds."""
    seed_quality = {fid: quality.quality_report(m) for fid, m in ds.fragments.items()}
    out = {}
    for row in ds.blends:
        report = quality.quality_report(blend_motions[row.blend_id])
        flagged, reasons = quality.compare_to_seeds(
            report, [seed_quality[row.fragment_i], seed_quality[row.fragment_j]]
        )
        out[row.blend_id] = (report, flagged, reasons)
    return out


def _store_fragments(session: Session, ds, meta, created_by_id: int | None) -> dict[str, int]:
    """Each fragment as a take of its own and a whole-take fragment; file id -> fragment id."""
    frag_ids: dict[str, int] = {}
    for fid, motion in ds.fragments.items():
        info = meta.get(fid, {})
        take = add_take_from_motion(
            session,
            motion,
            name=(info.get("take") or f"imported {fid}")[:255],
            performer=(info.get("performer") or "")[:255],
            description=f"imported dataset fragment {fid}",
            source="upload",
            created_by_id=created_by_id,
        )
        frag = Fragment(
            take_id=take.id, start=0, end=motion.n_frames,
            action=(info.get("action") or UNNAMED_ACTION)[:128],
        )
        session.add(frag)
        session.flush()
        frag_ids[fid] = frag.id
    return frag_ids


def _store_blends(session: Session, ds, blend_motions, blend_quality, frag_ids) -> dict[str, int]:
    """Each blend with its stored motion and quality (``method = "imported"``); file id ->
    blend id."""
    blend_ids: dict[str, int] = {}
    for seed, row in enumerate(ds.blends):
        motion = blend_motions[row.blend_id]
        report, flagged, reasons = blend_quality[row.blend_id]
        blend = Blend(
            fragment_i_id=frag_ids[row.fragment_i],
            fragment_j_id=frag_ids[row.fragment_j],
            alpha=float(row.alpha),
            seed=seed,
            method="imported",
            n_frames=motion.n_frames,
            motion_npz=motion_to_npz(motion),
            quality=json_ready(dict(report, flag_reasons=reasons)),
            flagged=bool(flagged),
        )
        session.add(blend)
        session.flush()
        blend_ids[row.blend_id] = blend.id
    return blend_ids


def _store_labels(session: Session, ds, frag_ids, blend_ids, created_by_id: int | None) -> None:
    """Every label with its values and annotator (unknown annotators become experts; the
    reserved ``@estimate`` annotator marks machine estimates)."""
    users = _annotators(
        session, {r.annotator for r in ds.labels if r.annotator not in ("", ESTIMATE_ANNOTATOR)}
    )
    for lab in ds.labels:
        kind, number = (
            ("fragment", frag_ids[lab.item_id]) if lab.item_id in frag_ids
            else ("blend", blend_ids[lab.item_id])
        )
        estimate = lab.annotator == ESTIMATE_ANNOTATOR
        session.add(Label(
            item_key=item_key(kind, number),
            fragment_id=number if kind == "fragment" else None,
            blend_id=number if kind == "blend" else None,
            annotator_id=None if estimate else users.get(lab.annotator, created_by_id),
            source="estimate" if estimate else "expert",
            is_repeat=False,
            flow=lab.flow, weight=lab.weight, time=lab.time,
        ))
    session.flush()
