"""Timestamps: aware UTC in Python and an explicit offset in JSON, on both databases."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta, timezone

import sqlalchemy as sa

from app.tables import Base
from app.tables.base import UTCDateTime
from app.tables.jobs import Job
from tests.factories import tiny_bvh


def _is_utc_with_offset(text: str) -> bool:
    value = datetime.fromisoformat(text)
    return value.tzinfo is not None and value.utcoffset() == timedelta(0)


def test_every_timestamp_column_is_utc_datetime():
    naive = [
        f"{table.name}.{column.name}"
        for table in Base.metadata.sorted_tables
        for column in table.columns
        if isinstance(column.type, sa.DateTime) and not isinstance(column.type, UTCDateTime)
    ]
    assert naive == []


def test_api_timestamps_carry_an_offset(client, admin, session):
    r = client.post(
        "/api/v1/takes", files={"file": ("w.bvh", tiny_bvh().encode(), "text/plain")},
        headers=admin.headers,
    )
    assert r.status_code == 201
    assert _is_utc_with_offset(r.json()["created_at"]), r.json()["created_at"]
    take = client.get(f"/api/v1/takes/{r.json()['id']}", headers=admin.headers).json()
    assert _is_utc_with_offset(take["created_at"]), take["created_at"]
    listed = client.get("/api/v1/takes", headers=admin.headers).json()["items"][0]
    assert _is_utc_with_offset(listed["created_at"])

    started = datetime(2026, 12, 17, 21, 52, 40, 533771, tzinfo=timezone(timedelta(hours=2)))
    job = Job(kind="demo.noop", status="running", started_at=started, created_by_id=admin.id)
    session.add(job)
    session.commit()
    body = client.get(f"/api/v1/jobs/{job.id}", headers=admin.headers).json()
    for field in ("created_at", "started_at"):
        assert _is_utc_with_offset(body[field]), (field, body[field])
    assert datetime.fromisoformat(body["started_at"]) == started  # same instant, in UTC
    assert body["finished_at"] is None


def test_values_read_back_aware_in_utc(session):
    local = datetime(2026, 6, 1, 12, 0, tzinfo=timezone(timedelta(hours=-5)))
    naive = datetime(2026, 6, 1, 12, 0)  # taken as UTC
    job = Job(kind="demo.noop", started_at=local, finished_at=naive)
    session.add(job)
    session.commit()
    session.expire_all()
    row = session.get(Job, job.id)
    assert row.started_at == local and row.started_at.tzinfo == UTC
    assert row.finished_at == naive.replace(tzinfo=UTC) and row.finished_at.tzinfo == UTC
    assert row.created_at.tzinfo == UTC
    # Core queries get the column type too
    value = session.scalar(sa.select(Job.__table__.c.started_at).where(Job.id == job.id))
    assert value.tzinfo == UTC and value == local
