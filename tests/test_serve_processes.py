"""``motionstyle serve --processes N``: several web server processes on PostgreSQL, refused on
the embedded SQLite database."""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from app.api.deps import SESSION_COOKIE
from app.cli import main
from tests.dbfixtures import create_postgres_database, drop_postgres_database

REPO_ROOT = Path(__file__).resolve().parent.parent


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _children(pid: int) -> list[int]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(c) for c in path.read_text().split()] if path.exists() else []


def _serving_children(pid: int) -> list[int]:
    """The server's child processes that run an app (uvicorn spawns one per process)."""
    found = []
    for child in _children(pid):
        try:
            cmdline = Path(f"/proc/{child}/cmdline").read_bytes()
        except OSError:
            continue
        if b"multiprocessing" in cmdline and b"resource_tracker" not in cmdline:
            found.append(child)
    return found


@pytest.mark.parametrize("processes", ["2", "0"])
def test_sqlite_is_served_from_one_process(tmp_path, monkeypatch, capsys, processes):
    monkeypatch.setenv("MOTIONSTYLE_DATABASE_URL", "")
    monkeypatch.setenv("MOTIONSTYLE_VAR_DIR", str(tmp_path))
    assert main(["serve", "--processes", processes]) == 2
    err = capsys.readouterr().err
    assert "--processes" in err
    assert ("needs PostgreSQL" in err) if processes == "2" else ("at least 1" in err)
    assert not (tmp_path / "motionstyle.db").exists()  # refused before anything was made


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_two_processes_serve_postgres_with_one_secret(postgres_admin_url, tmp_path):
    url = create_postgres_database(postgres_admin_url)
    port = _free_port()
    log = tmp_path / "serve.log"
    env = {
        **os.environ,
        "MOTIONSTYLE_DATABASE_URL": url,
        "MOTIONSTYLE_ENVIRONMENT": "test",  # no secret given: one is generated per settings
        "MOTIONSTYLE_SECRET_KEY": "",
        "MOTIONSTYLE_IN_PROCESS_WORKER": "false",
        "MOTIONSTYLE_SEED_DEMO": "false",
        "MOTIONSTYLE_VAR_DIR": str(tmp_path),
    }
    with log.open("w") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "app.cli", "serve", "--processes", "2", "--port", str(port)],
            cwd=REPO_ROOT, env=env, stdout=out, stderr=subprocess.STDOUT,
        )
    try:
        base = f"http://127.0.0.1:{port}"
        deadline = time.monotonic() + 120
        while True:  # wait for the state: both processes started and one answering
            assert proc.poll() is None, log.read_text()
            try:
                ready = httpx.get(f"{base}/readyz", timeout=5).status_code == 200
            except httpx.HTTPError:
                ready = False
            if ready and len(_serving_children(proc.pid)) == 2:
                break
            assert time.monotonic() < deadline, "no 2 processes:\n" + log.read_text()
            time.sleep(0.2)
        text = log.read_text()
        codes = re.findall(r"#login=(\S+)", text)
        assert len(codes) == 1, text  # the first admin is made and announced once
        login = httpx.post(f"{base}/api/v1/auth/login", json={"code": codes[0]}, timeout=10)
        assert login.status_code == 200, login.text
        cookie = login.cookies[SESSION_COOKIE]
        # the code was hashed by the parent, the session by one process; every other
        # request opens a fresh connection, which the kernel hands to either process: all
        # of them must know the session, so both processes have the parent's secret
        answers = [
            httpx.get(f"{base}/api/v1/auth/me", cookies={SESSION_COOKIE: cookie},
                      timeout=10).status_code
            for _ in range(40)
        ]
        assert answers == [200] * 40
        assert len(_serving_children(proc.pid)) == 2  # neither process fell over
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        drop_postgres_database(postgres_admin_url, url)
