"""Browser tests: the real service on 127.0.0.1 and Debian's Chromium.

``ui_server`` (session scope) migrates a temporary SQLite database, creates one user per role
through the users service, starts the app in a subprocess the way ``motionstyle serve`` does
(``uvicorn --factory app.main:create_app``; in-process worker on, no demo seed) on a free port,
and uploads a small corpus through the API: three demo-figure takes (``app.demo.corpus``) with
their five action fragments each. ``browser`` is a headless Chromium; ``open_as`` opens a
fresh context logged in through the one-time login link.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import pytest

from tests.conftest import REPO_ROOT

CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--enable-unsafe-swiftshader",  # WebGL through SwiftShader without a GPU
]
N_DEMO_TAKES = 3
SERVER_START_TIMEOUT_S = 60.0


@dataclass
class Account:
    id: int
    name: str
    role: str
    token: str

    @property
    def headers(self) -> dict[str, str]:
        return {"Authorization": f"Bearer {self.token}"}


@dataclass
class UiServer:
    url: str
    db_url: str
    accounts: dict[str, Account]
    take_ids: list[int] = field(default_factory=list)
    fragment_ids: list[int] = field(default_factory=list)
    log_path: Path | None = None

    def api(self, role: str = "admin") -> httpx.Client:
        return httpx.Client(
            base_url=f"{self.url}/api/v1", headers=self.accounts[role].headers, timeout=60
        )

    def log_tail(self, n: int = 40) -> str:
        if not self.log_path or not self.log_path.exists():
            return ""
        return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-n:])


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _create_accounts(db_url: str) -> dict[str, Account]:
    from app.db import build_engine, build_session_factory
    from app.migrate import migrate
    from app.services.users import create_user

    migrate(db_url)
    engine = build_engine(db_url)
    accounts = {}
    try:
        with build_session_factory(engine)() as session:
            for name, role in [("admin1", "admin"), ("expert1", "expert"),
                               ("expert2", "expert"), ("client1", "client")]:
                user, token = create_user(session, name, role)
                accounts[name] = Account(user.id, name, role, token)
    finally:
        engine.dispose()
    accounts["admin"] = accounts["admin1"]
    accounts["expert"] = accounts["expert1"]
    accounts["client"] = accounts["client1"]
    return accounts


def _wait_ready(url: str, proc: subprocess.Popen, log: Path) -> None:
    deadline = time.monotonic() + SERVER_START_TIMEOUT_S
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"the server exited with {proc.returncode}:\n{log.read_text()}")
        try:
            if httpx.get(f"{url}/readyz", timeout=2).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.2)
    raise RuntimeError(f"the server did not become ready in {SERVER_START_TIMEOUT_S} s")


def _seed_corpus(server: UiServer) -> None:
    """Upload demo-figure takes and their action fragments through the API."""
    from app.demo.corpus import demo_corpus

    with server.api("admin") as api:
        for take in demo_corpus(n_performers=N_DEMO_TAKES):
            r = api.post(
                "/takes",
                files={"file": (f"{take.performer}.bvh", take.bvh_text.encode(), "text/plain")},
                data={"name": take.name, "performer": take.performer,
                      "description": take.description},
            )
            assert r.status_code == 201, r.text
            take_id = r.json()["id"]
            server.take_ids.append(take_id)
            for start, end, action in take.fragments:
                r = api.post(f"/takes/{take_id}/fragments",
                             json={"start": start, "end": end, "action": action})
                assert r.status_code == 201, r.text
                server.fragment_ids.append(r.json()["id"])


@pytest.fixture(scope="session")
def ui_server(chromium_path, tmp_path_factory) -> Iterator[UiServer]:
    base = tmp_path_factory.mktemp("ui")
    db_url = f"sqlite:///{base / 'ui.db'}"
    accounts = _create_accounts(db_url)
    port = _free_port()
    env = {
        **os.environ,
        "MOTIONSTYLE_ENVIRONMENT": "test",
        "MOTIONSTYLE_DATABASE_URL": db_url,
        "MOTIONSTYLE_VAR_DIR": str(base),
        "MOTIONSTYLE_SEED_DEMO": "false",
        "MOTIONSTYLE_IN_PROCESS_WORKER": "true",
        "MOTIONSTYLE_WORKER_POLL_INTERVAL_S": "0.2",
        "MOTIONSTYLE_RETRAIN_INTERVAL_S": "0",
        "MOTIONSTYLE_FRONTEND_DIR": str(REPO_ROOT / "frontend"),
    }
    log = base / "server.log"
    with log.open("wb") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "uvicorn", "--factory", "app.main:create_app",
             "--host", "127.0.0.1", "--port", str(port), "--log-level", "warning"],
            cwd=REPO_ROOT, env=env, stdout=out, stderr=subprocess.STDOUT,
        )
    url = f"http://127.0.0.1:{port}"
    try:
        _wait_ready(url, proc, log)
        server = UiServer(url=url, db_url=db_url, accounts=accounts, log_path=log)
        _seed_corpus(server)
        yield server
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@pytest.fixture(scope="session")
def browser(chromium_path):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(chromium_path), args=CHROMIUM_ARGS, headless=True)
        yield b
        b.close()


@pytest.fixture
def open_as(browser, ui_server):
    """``open_as(account_name, route="", viewport=(1280, 800))`` -> a logged-in page."""
    contexts = []

    def _open(name: str, route: str = "", viewport: tuple[int, int] = (1280, 800)):
        ctx = browser.new_context(viewport={"width": viewport[0], "height": viewport[1]},
                                  accept_downloads=True)
        contexts.append(ctx)
        page = ctx.new_page()
        page.console_errors = []  # uncaught script errors
        page.failed_requests = []  # "<status> <method> <url>" of every non-2xx answer
        page.on("pageerror", lambda exc: page.console_errors.append(str(exc)))
        page.on("response", lambda r: r.status >= 400 and page.failed_requests.append(
            f"{r.status} {r.request.method} {r.url}"))
        token = ui_server.accounts[name].token
        page.goto(f"{ui_server.url}/#login={token}")
        page.wait_for_selector("#logout:not([hidden])")
        if route:
            page.goto(f"{ui_server.url}/#/{route}")
            page.wait_for_selector(f"main[data-page='{route}']")
        return page

    yield _open
    for ctx in contexts:
        ctx.close()
