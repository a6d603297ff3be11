"""Takes service: motion storage round trip, limits, real data."""

from __future__ import annotations

import numpy as np
import pytest

from app.errors import PayloadTooLarge
from app.motion import bvh
from app.motion.errors import BVHError
from app.services import takes as svc
from app.services.motion_views import load_item_motion, motion_view
from app.services.skeletons import motion_from_npz, motion_to_npz
from tests.factories import FragmentFactory, tiny_bvh


def test_npz_round_trip_is_exact_and_pickle_free():
    motion = bvh.parse(tiny_bvh(9, seed=4))
    data = motion_to_npz(motion)
    back = motion_from_npz(data)
    assert back.skeleton == motion.skeleton
    assert back.frame_time == motion.frame_time
    np.testing.assert_array_equal(back.rotations, motion.rotations)
    np.testing.assert_array_equal(back.translations, motion.translations)
    with np.load(__import__("io").BytesIO(data), allow_pickle=False) as npz:
        assert set(npz.files) == {"rotations", "translations", "frame_time", "skeleton"}
    with pytest.raises(ValueError):
        motion_from_npz(b"not an archive")


def test_create_take_limits(session):
    data = tiny_bvh(20).encode()
    with pytest.raises(PayloadTooLarge):
        svc.create_take(session, data, max_bytes=len(data) - 1)
    with pytest.raises(BVHError):
        svc.create_take(session, data, max_frames=19)
    take = svc.create_take(session, data, filename="C:\\mocap\\Dance 1.bvh", max_frames=20)
    assert take.name == "Dance 1" and take.n_frames == 20


def test_add_take_from_motion_and_fragment_motion(session):
    motion = bvh.parse(tiny_bvh(10, seed=7))
    take = svc.add_take_from_motion(session, motion, name="result")
    session.commit()
    assert take.source == "transfer"
    assert bvh.parse(take.original_bvh.decode()).n_frames == 10
    frag = FragmentFactory(take=take, start=2, end=6)
    sliced = load_item_motion(session, "fragment", frag.id)
    np.testing.assert_allclose(sliced.rotations, motion.rotations[2:6], atol=1e-6)


@pytest.mark.realdata
def test_bandai_take_upload_and_view(session, bandai_dir):
    path = sorted(bandai_dir.rglob("*.bvh"))[0]
    data = path.read_bytes()
    take = svc.create_take(session, data, filename=path.name)
    assert take.original_bvh == data
    motion = svc.load_take_motion(session, take.id)
    assert motion.n_joints == 22 and abs(motion.fps - 30) < 1e-3
    view = motion_view(motion.slice(0, 5))
    assert len(view["positions"]) == 5 * 22 * 3
    assert set(view["foot_joints"]) == {"left", "right"}


@pytest.mark.realdata
def test_bandai_view_has_contacts(bandai_dir):
    path = sorted(bandai_dir.rglob("*.bvh"))[0]
    motion = bvh.parse(path.read_text()).slice(0, 60)
    view = motion_view(motion)
    assert set(view["contacts"]) == {"left", "right"}
    assert len(view["contacts"]["left"]) == 60
    assert set(view["contacts"]["left"]) <= {0, 1}
    assert any(view["contacts"]["left"]) or any(view["contacts"]["right"])
    assert view["joints"][view["foot_joints"]["left"]]["name"].endswith("_L")
