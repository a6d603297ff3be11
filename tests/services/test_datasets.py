"""Dataset export / import: folder format, round trip, the offline reader, bad zips."""

from __future__ import annotations

import io
import zipfile

import pytest
import sqlalchemy as sa

from app.errors import InvalidInput, PayloadTooLarge
from app.folders import dataset as folder
from app.services import datasets
from app.style import dataset as dataset_format
from app.tables import Blend, Fragment, Label, Take, User
from tests.dbfixtures import empty_all_tables
from tests.factories import LabelFactory, UserFactory
from tests.ml_data import count, prepare_small

MAX = 20 * 1024 * 1024


@pytest.fixture
def prepared(session, session_factory, test_settings):
    prepare_small(session, session_factory, test_settings, blends=8)
    session.rollback()
    expert = UserFactory(name="ana", role="expert")
    blend = session.scalar(sa.select(Blend).order_by(Blend.id))
    LabelFactory(annotator=expert, blend=blend, flow=1.25, weight=-0.5, time=2.0)
    return session


def _labels(session) -> list[tuple]:
    session.expire_all()
    names = {u.id: u.name for u in session.scalars(sa.select(User))}
    return sorted(
        (lab.source, names.get(lab.annotator_id), round(lab.flow, 4), round(lab.weight, 4),
         round(lab.time, 4))
        for lab in session.scalars(sa.select(Label))
    )


def test_export_is_the_folder_format_the_offline_reader_reads(prepared, tmp_path):
    data, counts = datasets.export_dataset(prepared)
    assert counts == {"fragments": 20, "blends": 8, "labels": 20 + 8 + 1}
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        names = set(zf.namelist())
        zf.extractall(tmp_path)
    assert {"blends.csv", "labels.csv", "fragments.csv"} <= names
    assert len([n for n in names if n.startswith("fragments/")]) == 20
    ds = folder.read_dataset(tmp_path, check_blend_files=True)
    assert len(ds.fragments) == 20 and len(ds.blends) == 8 and len(ds.labels) == 29
    ana = [lab for lab in ds.labels if lab.annotator == "ana"]
    assert len(ana) == 1 and ana[0].flow == 1.25
    assert sum(lab.annotator == datasets.ESTIMATE_ANNOTATOR for lab in ds.labels) == 28


def test_round_trip_through_an_empty_database(prepared, engine):
    data, _ = datasets.export_dataset(prepared)
    before = _labels(prepared)
    alphas = sorted(prepared.scalars(sa.select(Blend.alpha)))
    frames = sorted(f.n_frames for f in prepared.scalars(sa.select(Fragment)))
    prepared.close()
    empty_all_tables(engine)
    admin = UserFactory(name="root", role="admin")
    counts = datasets.import_dataset(prepared, data, created_by_id=admin.id, max_bytes=MAX)
    assert counts == {"fragments": 20, "blends": 8, "labels": 29}
    assert sorted(prepared.scalars(sa.select(Blend.alpha))) == pytest.approx(alphas)
    assert sorted(f.n_frames for f in prepared.scalars(sa.select(Fragment))) == frames
    actions = {f.action for f in prepared.scalars(sa.select(Fragment))}
    assert actions == {"step_forward", "wave", "bow", "reach_up", "turn"}
    assert _labels(prepared) == before  # values, sources and annotators survive
    assert {b.method for b in prepared.scalars(sa.select(Blend))} == {"imported"}
    # and exporting again gives the same blend table and labels
    again, _ = datasets.export_dataset(prepared)
    with zipfile.ZipFile(io.BytesIO(again)) as zf:
        rows = dataset_format.parse_labels_csv(zf.read("labels.csv").decode())
    assert sorted((r.flow, r.weight, r.time, r.annotator) for r in rows) == sorted(
        (r.flow, r.weight, r.time, r.annotator)
        for r in dataset_format.parse_labels_csv(zipfile.ZipFile(io.BytesIO(data)).read(
            "labels.csv").decode())
    )


def _zip(files: dict[str, str | bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name, content in files.items():
            zf.writestr(name, content)
    return buf.getvalue()


@pytest.mark.parametrize(
    ("files", "match"),
    [
        ({"notes.txt": "hi"}, "unexpected file"),
        ({"../evil.csv": "x"}, "unsafe path"),
        ({"/etc/labels.csv": "x"}, "unsafe path"),
        ({"labels.csv": "item_id,flow,weight,time\n"}, "^dataset: the zip: no fragments/ folder"),
        ({"fragments/f1.bvh": "HIERARCHY\nnonsense"}, "fragments/f1.bvh"),
    ],
)
def test_bad_zips_are_refused_and_nothing_is_written(session, files, match):
    admin = UserFactory(role="admin")
    with pytest.raises(InvalidInput, match=match):
        datasets.import_dataset(session, _zip(files), created_by_id=admin.id, max_bytes=MAX)
    with pytest.raises(InvalidInput, match="not a zip"):
        datasets.import_dataset(session, b"PK-not", created_by_id=admin.id, max_bytes=MAX)
    assert count(session, Take) == count(session, Blend) == count(session, Label) == 0


def test_labels_out_of_range_and_zip_bombs(prepared, engine):
    data, _ = datasets.export_dataset(prepared)
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        files = {n: zf.read(n) for n in zf.namelist()}
    files["labels.csv"] = files["labels.csv"].decode().replace("1.2500", "3.5000").encode()
    prepared.close()
    empty_all_tables(engine)
    admin = UserFactory(role="admin")
    with pytest.raises(InvalidInput, match=r"outside \[-3, 3\]"):
        datasets.import_dataset(prepared, _zip(files), created_by_id=admin.id, max_bytes=MAX)
    big = _zip({"fragments/f1.bvh": b"0" * 10_000})
    with pytest.raises(PayloadTooLarge):
        datasets.import_dataset(prepared, big, created_by_id=admin.id, max_bytes=100)
    assert count(prepared, Take) == 0


def test_a_label_given_twice_is_refused(prepared, engine):
    data, _ = datasets.export_dataset(prepared)
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        files = {n: zf.read(n) for n in zf.namelist()}
    lines = files["labels.csv"].decode().splitlines(keepends=True)
    files["labels.csv"] = "".join(lines + [lines[-1]]).encode()
    prepared.close()
    empty_all_tables(engine)
    admin = UserFactory(role="admin")
    with pytest.raises(InvalidInput, match=r"by annotator .ana. already labelled on line"):
        datasets.import_dataset(prepared, _zip(files), created_by_id=admin.id, max_bytes=MAX)
    assert count(prepared, Take) == count(prepared, Label) == 0


def test_undecodable_files_are_invalid_input(session):
    admin = UserFactory(role="admin")
    from app.demo.corpus import demo_corpus

    text = demo_corpus(n_performers=1)[0].bvh_text
    files = {"fragments/f1.bvh": text, "fragments.csv": b"\xff\xfe\x00bad",
             "blends.csv": "blend_id,fragment_i,fragment_j,alpha\n"}
    with pytest.raises(InvalidInput, match="dataset"):
        datasets.import_dataset(session, _zip(files), created_by_id=admin.id, max_bytes=MAX)
    files["fragments.csv"] = "fragment_id,action\nf1,wave\n"
    files["blends/b1.bvh"] = b"\xff\xfe not text"
    files["blends.csv"] = "blend_id,fragment_i,fragment_j,alpha\nb1,f1,f1,0.5\n"
    with pytest.raises(InvalidInput, match="dataset"):
        datasets.import_dataset(session, _zip(files), created_by_id=admin.id, max_bytes=MAX)
    assert count(session, Take) == 0
