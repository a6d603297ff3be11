"""``motionstyle worker --check``: the container healthcheck of docker-compose.yml."""

import socket

from app.cli.worker_cmd import check_alive
from app.db import build_engine, build_session_factory
from app.settings import Settings
from app.tables import WorkerHeartbeat
from app.tables.base import utcnow


def _settings(tmp_path):
    return Settings(database_url=f"sqlite:///{tmp_path / 'check.db'}", var_dir=tmp_path)


def test_check_fails_without_a_live_worker_and_passes_with_one(tmp_path, capsys):
    from app.migrate import migrate

    settings = _settings(tmp_path)
    migrate(settings.resolved_database_url)
    assert check_alive(settings) == 1

    engine = build_engine(settings.resolved_database_url)
    with build_session_factory(engine)() as session:
        session.add(
            WorkerHeartbeat(
                worker_id="w-check",
                hostname=socket.gethostname(),
                pid=1,
                last_seen_at=utcnow(),
                state="idle",
            )
        )
        session.commit()
    engine.dispose()
    assert check_alive(settings) == 0
    assert "1 live worker(s)" in capsys.readouterr().out
