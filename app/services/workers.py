"""Worker heartbeats: each worker's row in ``worker_heartbeats`` (written by the worker, read by
``GET /workers`` and ``motionstyle worker --check``)."""

from __future__ import annotations

import os
import socket
from datetime import UTC, datetime, timedelta
from typing import Any

from sqlalchemy import func, select, update
from sqlalchemy.orm import Session

from app.settings import Settings
from app.tables.base import utcnow
from app.tables.jobs import WorkerHeartbeat

__all__ = ["list_workers", "register_worker", "write_worker_state"]

WORKER_ALIVE_HEARTBEATS = 3  # a worker is alive if seen within this many heartbeat intervals
HEARTBEAT_RETENTION = timedelta(days=1)  # rows of workers not seen for this long are removed

HEARTBEATS = WorkerHeartbeat.__table__


def register_worker(session: Session, worker_id: str, now: datetime) -> None:
    """Add (or reset) ``worker_id``'s row as ``idle`` and drop rows of long-gone workers;
    commits."""
    session.execute(
        HEARTBEATS.delete().where(HEARTBEATS.c.last_seen_at < now - HEARTBEAT_RETENTION)
    )
    session.merge(
        WorkerHeartbeat(
            worker_id=worker_id,
            hostname=socket.gethostname()[:255],
            pid=os.getpid(),
            started_at=now,
            last_seen_at=now,
            current_job_id=None,
            state="idle",
        )
    )
    session.commit()


def write_worker_state(
    conn: Any, worker_id: str, now: datetime, state: str, current_job_id: int | None
) -> None:
    """Record that ``worker_id`` is alive in ``state`` (on ``conn``; the caller commits)."""
    res = conn.execute(
        update(HEARTBEATS)
        .where(HEARTBEATS.c.worker_id == worker_id)
        .values(last_seen_at=now, current_job_id=current_job_id, state=state)
    )
    if res.rowcount == 0:
        conn.execute(
            HEARTBEATS.insert().values(
                worker_id=worker_id,
                hostname=socket.gethostname()[:255],
                pid=os.getpid(),
                started_at=now,
                last_seen_at=now,
                current_job_id=current_job_id,
                state=state,
            )
        )


def list_workers(
    session: Session,
    settings: Settings,
    *,
    now: datetime | None = None,
    include_stopped: bool = True,
    limit: int = 100,
    offset: int = 0,
) -> tuple[list[dict[str, Any]], int]:
    """Worker heartbeats, most recently seen first, each with ``alive``.

    A worker is alive when its state is not ``stopped`` and it was seen within
    ``WORKER_ALIVE_HEARTBEATS`` heartbeat intervals.
    """
    now = now or utcnow()
    window_s = WORKER_ALIVE_HEARTBEATS * settings.heartbeat_interval_s
    conditions = [] if include_stopped else [WorkerHeartbeat.state != "stopped"]
    total = (
        session.scalar(select(func.count()).select_from(WorkerHeartbeat).where(*conditions)) or 0
    )
    rows = session.scalars(
        select(WorkerHeartbeat)
        .where(*conditions)
        .order_by(WorkerHeartbeat.last_seen_at.desc(), WorkerHeartbeat.worker_id)
        .limit(limit)
        .offset(offset)
    ).all()
    items = []
    for hb in rows:
        seen = hb.last_seen_at if hb.last_seen_at.tzinfo else hb.last_seen_at.replace(tzinfo=UTC)
        items.append(
            {
                "worker_id": hb.worker_id,
                "hostname": hb.hostname,
                "pid": hb.pid,
                "state": hb.state,
                "current_job_id": hb.current_job_id,
                "last_seen_at": seen,
                "alive": hb.state != "stopped" and (now - seen).total_seconds() <= window_s,
            }
        )
    return items, int(total)
