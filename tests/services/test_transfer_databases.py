"""The transfer database a worker keeps per model: built once, rebuilt when the model or its
stored fragments change, and a kept one restyles exactly like a fresh one."""

from __future__ import annotations

import numpy as np
import pytest
import sqlalchemy as sa

from app.errors import NotFound
from app.services import transfer_databases, transfers
from app.services.fragments import delete_fragment, load_fragment_motion, load_fragment_motions
from app.services.takes import load_take_motion
from app.services.trained_models import active_model, load_model_artifact
from app.tables import Blend, Fragment, Label, Take
from tests.factories import UserFactory
from tests.ml_data import assert_succeeded, prepare_small, run_jobs


@pytest.fixture
def prepared(session, session_factory, test_settings):
    prepare_small(session, session_factory, test_settings)
    session.rollback()
    transfer_databases.database_cache().clear()
    yield session
    transfer_databases.database_cache().clear()


def _model(session):
    model = active_model(session)
    return model, load_model_artifact(model)


def test_fragment_motions_are_read_per_take_and_equal_one_by_one(prepared):
    ids = list(prepared.scalars(sa.select(Fragment.id).order_by(Fragment.id.desc())))[:12]
    ids = ids[::2] + ids[1::2]  # any order, fragments of several takes
    together = load_fragment_motions(prepared, ids)
    assert len(together) == len(ids)
    for fid, motion in zip(ids, together, strict=True):
        alone = load_fragment_motion(prepared, fid)
        assert motion.n_frames == alone.n_frames
        np.testing.assert_array_equal(motion.rotations, alone.rotations)
        np.testing.assert_array_equal(motion.translations, alone.translations)
        assert motion.rotations.base is None  # its own frames: the take is not kept alive
    with pytest.raises(NotFound, match="fragment 999999 does not exist"):
        load_fragment_motions(prepared, [ids[0], 999999])


def test_the_database_is_kept_until_the_model_or_its_fragments_change(prepared):
    cache = transfer_databases.database_cache()
    model, artifact = _model(prepared)
    first = transfer_databases.model_database(prepared, model, artifact)
    assert (cache.hits, cache.misses, len(cache)) == (0, 1, 1)
    again = transfer_databases.model_database(prepared, model, artifact)
    assert again is first and cache.hits == 1

    # a medoid flag changes (re-matching): built again
    seed_ids = [int(i) for i in artifact.fragment_ids]
    row = prepared.get(Fragment, seed_ids[0])
    row.is_medoid = not row.is_medoid
    prepared.commit()
    flipped = transfer_databases.model_database(prepared, model, artifact)
    assert flipped is not first and cache.misses == 2
    assert list(flipped.medoids) != list(first.medoids)

    # a seed fragment is deleted: built again without it
    victim = seed_ids[-1]
    blends = sa.select(Blend.id).where(sa.or_(Blend.fragment_i_id == victim,
                                              Blend.fragment_j_id == victim))
    prepared.execute(sa.delete(Label).where(Label.blend_id.in_(blends)))
    prepared.execute(sa.delete(Blend).where(Blend.id.in_(blends)))
    prepared.commit()
    delete_fragment(prepared, victim)
    fewer = transfer_databases.model_database(prepared, model, artifact)
    assert fewer.n_fragments == first.n_fragments - 1
    assert seed_ids[-1] not in fewer.ids
    assert cache.misses == 3 and len(cache) == transfer_databases.DATABASE_CACHE_SIZE


def test_a_kept_database_restyles_exactly_like_a_fresh_one(prepared, session_factory,
                                                         test_settings):
    admin = UserFactory(role="admin")
    take = prepared.scalar(sa.select(Take).where(Take.source == "demo").order_by(Take.id))
    cache = transfer_databases.database_cache()
    results = []
    for _ in range(2):
        row, _job = transfers.create_transfer(
            prepared, take_id=take.id, target={"flow": 1.5, "weight": -1.0, "time": 0.5},
            user=admin,
        )
        assert_succeeded(run_jobs(session_factory, test_settings, prepared))
        prepared.expire_all()
        out = transfers.get_transfer(prepared, row.id, user=admin)
        results.append((load_take_motion(prepared, out["result_take_id"]), out["report"]))
    assert (cache.misses, cache.hits) == (1, 1)  # the second transfer used the kept one
    (a, report_a), (b, report_b) = results
    np.testing.assert_array_equal(a.rotations, b.rotations)
    np.testing.assert_array_equal(a.translations, b.translations)
    assert report_a["snippets"] == report_b["snippets"]


def test_the_cache_is_bounded_and_least_recently_used_goes_first():
    cache = transfer_databases.DatabaseCache(maxsize=2)
    a, b, c = object(), object(), object()
    cache.put(("a",), a)
    cache.put(("b",), b)
    assert cache.get(("a",)) is a  # "b" is now the least recently used
    cache.put(("c",), c)
    assert cache.get(("b",)) is None
    assert cache.get(("a",)) is a and cache.get(("c",)) is c
    with pytest.raises(ValueError, match="maxsize"):
        transfer_databases.DatabaseCache(maxsize=0)
