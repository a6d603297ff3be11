"""Hostile BVH uploads through ``POST /takes``: a 4xx ``{code, detail}``, nothing stored."""

from __future__ import annotations

import pytest
import sqlalchemy as sa

from app.motion import bvh
from app.motion.errors import MotionError
from app.tables import Take
from tests.factories import tiny_bvh
from tests.hostile_bvh import PARSE_LIMITS, mutation_cases, sibling_bomb, structural_cases

N_CASES = 200


def _count(session) -> int:
    session.rollback()
    return session.scalar(sa.select(sa.func.count()).select_from(Take))


def _upload(client, who, data: bytes, filename: str = "hostile.bvh"):
    return client.post(
        "/api/v1/takes", files={"file": (filename, data, "text/plain")}, headers=who.headers
    )


def _worst_cases() -> list[tuple[str, bytes]]:
    """Every structural attack, then refused mutations up to ``N_CASES``."""
    chosen = [(c.name, c.text.encode("utf-8", "surrogatepass")) for c in structural_cases()]
    for case in mutation_cases(2_000, seed=16):
        if len(chosen) >= N_CASES:
            break
        try:
            bvh.parse(case.text, **PARSE_LIMITS)
        except MotionError:
            chosen.append((case.name, case.text.encode("utf-8", "surrogatepass")))
    return chosen


@pytest.mark.slow
def test_worst_hostile_uploads_are_4xx_and_store_nothing(client, admin, session):
    cases = _worst_cases()
    assert len(cases) == N_CASES
    codes = set()
    for name, data in cases:
        r = _upload(client, admin, data)
        assert 400 <= r.status_code < 500, (name, r.status_code, r.text[:300])
        body = r.json()
        assert set(body) == {"code", "detail"}, (name, body)
        assert body["detail"], name
        codes.add((r.status_code, body["code"]))
    assert codes <= {(422, "invalid_motion")}, codes
    assert _count(session) == 0


def test_memory_bomb_upload_is_a_clear_422(client, admin, session):
    """The issue's file: 909 KB, 30,000 static joints x 10,000 frames."""
    r = _upload(client, admin, sibling_bomb(30_000, 10_000).encode())
    assert r.status_code == 422
    assert r.json() == {
        "code": "invalid_motion", "detail": "line 505: more than 500 joints (the limit)"
    }
    r = _upload(client, admin, sibling_bomb(400, 5_000).encode())
    assert r.status_code == 422
    assert r.json() == {
        "code": "invalid_motion",
        "detail": "line 408: 5000 frames x 401 joints is 2005000 frame-joints, more than the "
        "limit of 2000000",
    }
    assert _count(session) == 0


def test_upload_limits_come_from_the_settings(app, client, admin, session):
    app.state.settings = app.state.settings.model_copy(
        update={"max_joints": 5, "max_frame_joints": 1_000, "min_fps": 20.0, "max_fps": 40.0}
    )
    r = _upload(client, admin, sibling_bomb(5, 2).encode())
    assert (r.status_code, r.json()["detail"]) == (422, "line 10: more than 5 joints (the limit)")
    r = _upload(client, admin, sibling_bomb(4, 201).encode())
    assert r.status_code == 422
    assert "201 frames x 5 joints is 1005 frame-joints" in r.json()["detail"]
    slow = sibling_bomb(4, 3).replace("Frame Time: 0.0333333", "Frame Time: 0.1")
    r = _upload(client, admin, slow.encode())
    assert r.status_code == 422
    assert r.json()["detail"] == (
        "line 13: 'Frame Time: 0.1' is 10 frames per second, outside the accepted 20 to 40"
    )
    assert _count(session) == 0
    assert _upload(client, admin, sibling_bomb(4, 200).encode()).status_code == 201


@pytest.mark.parametrize("token", ["1e-320", "1e308", "\u0661", "1_0", "0.0001", "2"])
def test_malformed_or_out_of_range_frame_time_is_422(client, admin, session, token):
    text = tiny_bvh().replace("Frame Time: 0.033333", f"Frame Time: {token}")
    r = _upload(client, admin, text.encode())
    assert r.status_code == 422, r.text
    assert r.json()["code"] == "invalid_motion"
    assert r.json()["detail"].startswith("line 28: 'Frame Time:")
    assert _count(session) == 0


@pytest.mark.parametrize("token", ["1e308", "-1e7", "1000000.5"])
def test_values_beyond_the_magnitude_are_422(client, admin, session, token):
    lines = tiny_bvh().split("\n")
    first = lines.index("Frame Time: 0.033333") + 1  # line 29
    vals = lines[first].split()
    vals[0] = token  # root X position of the first frame
    lines[first] = " ".join(vals)
    r = _upload(client, admin, "\n".join(lines).encode())
    assert r.status_code == 422, r.text
    assert r.json() == {
        "code": "invalid_motion",
        "detail": f"line 29: value {token!r} in frame 1, channel 1 is beyond the limit of "
        "+-1e+06 (file units or degrees)",
    }
    assert _count(session) == 0
    vals[0] = "1e6"
    lines[first] = " ".join(vals)
    r = _upload(client, admin, "\n".join(lines).encode())
    assert r.status_code == 201
    take_id = r.json()["id"]
    motion = client.get(f"/api/v1/takes/{take_id}/motion", headers=admin.headers)
    assert motion.status_code == 200
    assert "null" not in motion.text
