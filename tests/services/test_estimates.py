"""Machine estimates: every new fragment and blend gets one; the recompute task; reading."""

from __future__ import annotations

import io
import zipfile

import numpy as np
import pytest
import sqlalchemy as sa

from app.motion import bvh
from app.services import blends, datasets, estimates, fragments, matching, takes
from app.services.jobs import enqueue_job
from app.services.motion_views import load_item_motion
from app.style.effort import EffortEstimator, motion_descriptors
from app.tables import Blend, Fragment, Label, Take
from tests.factories import TakeFactory, UserFactory, tiny_bvh
from tests.ml_data import assert_succeeded, run_jobs, seed_small
from tests.style.rigid import move_joint


def _estimates(session) -> dict[str, tuple[float, float, float]]:
    session.rollback()
    session.expire_all()
    return {
        lab.item_key: (lab.flow, lab.weight, lab.time)
        for lab in session.scalars(sa.select(Label).where(Label.source == "estimate"))
    }


def _default(motion) -> np.ndarray:
    return EffortEstimator().predict(motion_descriptors(motion))[0]


def test_an_uploaded_takes_fragment_gets_its_estimate(session):
    text = tiny_bvh(60, seed=4)
    take = takes.create_take(session, text.encode(), filename="wave.bvh")
    frag = fragments.create_fragment(session, take.id, action="wave", start=5, end=50)
    got = _estimates(session)
    assert set(got) == {f"f:{frag.id}"}
    np.testing.assert_allclose(got[f"f:{frag.id}"], _default(bvh.parse(text).slice(5, 50)))
    # too short for descriptors: the fragment is stored, without an estimate
    short = fragments.create_fragment(session, take.id, action="blink", start=0, end=3)
    assert session.get(Fragment, short.id) is not None
    assert f"f:{short.id}" not in _estimates(session)


@pytest.mark.realdata
def test_the_same_clip_moved_20_m_gets_the_same_estimate(session, bandai_dir):
    """A Bandai bow uploaded twice, once with its body moved 20 m and turned 37 degrees
    (Hips channels; the helper root stays at the origin)."""
    clip = bvh.parse((bandai_dir / "dataset-1_bow_normal_001.bvh").read_text()).slice(0, 120)
    moved = move_joint(clip, 1, 37.0, [2000.0, 0.0, 0.0])
    ids = []
    for name, motion in (("bow", clip), ("bow moved", moved)):
        take = takes.create_take(session, bvh.dumps(motion).encode(), name=name)
        ids.append(fragments.create_fragment(session, take.id, action="bow", whole=True).id)
    got = _estimates(session)
    np.testing.assert_allclose(got[f"f:{ids[1]}"], got[f"f:{ids[0]}"], atol=1e-3)  # BVH text


def test_every_generated_blend_gets_its_estimate(session, session_factory, test_settings):
    seed_small(session)
    matching.enqueue_matching(session, n_clusters=5)
    assert_succeeded(run_jobs(session_factory, test_settings, session))
    blends.enqueue_blend_generation(session, count=5, seed=4)  # no estimate flag
    assert_succeeded(run_jobs(session_factory, test_settings, session))
    rows = list(session.scalars(sa.select(Blend).order_by(Blend.id)))
    got = _estimates(session)
    assert len(rows) == 5 and all(f"b:{b.id}" in got for b in rows)
    b = rows[0]
    np.testing.assert_allclose(got[f"b:{b.id}"], _default(load_item_motion(session, "blend", b.id)))


def test_demo_estimates_come_from_the_invariant_descriptors(session):
    seed_small(session, n_performers=1)
    got = _estimates(session)
    frags = list(session.scalars(sa.select(Fragment).order_by(Fragment.id)))
    assert len(got) == len(frags) == 5
    for f in frags:
        motion = load_item_motion(session, "fragment", f.id)
        turned = move_joint(motion, 0, 37.0, [2000.0, 0.0, -500.0])
        np.testing.assert_allclose(got[f"f:{f.id}"], _default(motion), atol=1e-9)
        np.testing.assert_allclose(got[f"f:{f.id}"], _default(turned), atol=1e-6)


def test_imported_items_without_an_estimate_get_one(session):
    a, b = bvh.parse(tiny_bvh(30, seed=1)), bvh.parse(tiny_bvh(30, seed=2))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("fragments/f1.bvh", bvh.dumps(a))
        zf.writestr("fragments/f2.bvh", bvh.dumps(b))
        zf.writestr("blends/b1.bvh", bvh.dumps(a))
        zf.writestr("blends.csv", "blend_id,fragment_i,fragment_j,alpha\nb1,f1,f2,0.5\n")
        zf.writestr("labels.csv", "item_id,flow,weight,time,annotator\nf2,1,1,1,@estimate\n")
    admin = UserFactory(role="admin")
    datasets.import_dataset(session, buf.getvalue(), created_by_id=admin.id, max_bytes=10**7)
    got = _estimates(session)
    ids = {t.name: t.id for t in session.scalars(sa.select(Take))}
    by_take = {f.take_id: f.id for f in session.scalars(sa.select(Fragment))}
    f1, f2 = by_take[ids["imported f1"]], by_take[ids["imported f2"]]
    blend = session.scalars(sa.select(Blend)).one()
    assert set(got) == {f"f:{f1}", f"f:{f2}", f"b:{blend.id}"}
    assert got[f"f:{f2}"] == (1.0, 1.0, 1.0)  # the zip's own estimate is kept
    np.testing.assert_allclose(got[f"f:{f1}"], _default(a), atol=1e-3)


def test_recompute_fills_in_missing_estimates_only(session, session_factory, test_settings):
    keep = TakeFactory(frames=30)
    f_keep = fragments.create_fragment(session, keep.id, action="a", whole=True)
    f_lost = fragments.create_fragment(session, TakeFactory(frames=30).id, action="b", whole=True)
    session.execute(sa.delete(Label).where(Label.item_key == f"f:{f_lost.id}"))
    session.execute(sa.update(Label).values(flow=2.0))  # a kept estimate is not touched
    session.commit()
    enqueue_job(session, estimates.RECOMPUTE_TASK, {})
    session.commit()
    jobs = run_jobs(session_factory, test_settings, session)
    assert_succeeded(jobs)
    assert jobs[-1].result == {"estimated": 1, "without_descriptors": 0, "mapping": "default"}
    got = _estimates(session)
    assert got[f"f:{f_keep.id}"][0] == 2.0
    motion = load_item_motion(session, "fragment", f_lost.id)
    np.testing.assert_allclose(got[f"f:{f_lost.id}"], _default(motion))


def test_reading_estimates_follows_the_project_setting(session):
    take = TakeFactory(frames=30)
    frag = fragments.create_fragment(session, take.id, action="a", whole=True)
    admin, expert = UserFactory(role="admin"), UserFactory(role="expert")
    assert estimates.estimates_shown_to(session, admin)
    assert not estimates.estimates_shown_to(session, expert)
    from app.schemas.fragments import FragmentRead
    from app.services.project import update_project_settings

    [hidden] = estimates.with_estimates(session, expert, "fragment", [frag], FragmentRead)
    [shown] = estimates.with_estimates(session, admin, "fragment", [frag], FragmentRead)
    assert hidden.estimate is None and shown.estimate is not None
    update_project_settings(session, {"show_estimates": True})
    [now] = estimates.with_estimates(session, expert, "fragment", [frag], FragmentRead)
    assert now.estimate == shown.estimate
