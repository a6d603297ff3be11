"""Browser tests: the real service on 127.0.0.1 and Debian's Chromium.

``ui_server`` (session scope) migrates a temporary SQLite database, creates one user per role
through the users service, starts the app in a subprocess the way ``motionstyle serve`` does
(``uvicorn --factory app.main:create_app``; in-process worker on, no demo seed) on a free port,
and uploads a small corpus through the API: three demo-figure takes (``app.demo.corpus``) with
their five action fragments each. ``browser`` is a headless Chromium; ``open_as`` opens a
fresh context logged in through a one-time login link (a fresh code per call, minted by the
admin API). ``trained_model`` (session scope)
prepares, through the API, what the transfer, compare and models pages need: matching, a
few blends, consistent labels by a separate expert account, and an active model.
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
# the server's MOTIONSTYLE_SECRET_KEY: the accounts' tokens are keyed with it
UI_SECRET_KEY = "ui-test-secret-key-not-for-production-0123456789"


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
    library_root: Path | None = None  # MOTIONSTYLE_LIBRARY_ROOT of the server

    def api(self, role: str = "admin") -> httpx.Client:
        return httpx.Client(
            base_url=f"{self.url}/api/v1", headers=self.accounts[role].headers, timeout=60
        )

    def login_code(self, name: str) -> str:
        """A fresh one-time login code for ``name`` (``POST /users/{id}/login-codes``)."""
        with self.api("admin") as api:
            r = api.post(f"/users/{self.accounts[name].id}/login-codes")
        assert r.status_code == 201, r.text
        return r.json()["code"]

    def wait_job(self, job: dict, timeout_s: float = 180.0) -> dict:
        """Poll GET /jobs/{id} as admin until the job finishes; fail unless it succeeded."""
        deadline = time.monotonic() + timeout_s
        with self.api("admin") as api:
            while time.monotonic() < deadline:
                job = api.get(f"/jobs/{job['id']}").json()
                if job["status"] in ("succeeded", "failed", "cancelled"):
                    break
                time.sleep(0.3)
        assert job["status"] == "succeeded", (job, self.log_tail())
        return job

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
                               ("expert2", "expert"), ("annotator", "expert"),
                               ("client1", "client")]:
                user, token = create_user(session, name, role, secret=UI_SECRET_KEY)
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
        "MOTIONSTYLE_SECRET_KEY": UI_SECRET_KEY,
        "MOTIONSTYLE_DATABASE_URL": db_url,
        "MOTIONSTYLE_VAR_DIR": str(base),
        "MOTIONSTYLE_SEED_DEMO": "false",
        "MOTIONSTYLE_IN_PROCESS_WORKER": "true",
        "MOTIONSTYLE_WORKER_POLL_INTERVAL_S": "0.2",
        "MOTIONSTYLE_RETRAIN_INTERVAL_S": "0",
        "MOTIONSTYLE_FRONTEND_DIR": str(REPO_ROOT / "frontend"),
        "MOTIONSTYLE_LIBRARY_ROOT": str(base / "libraries"),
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
        server = UiServer(url=url, db_url=db_url, accounts=accounts, log_path=log,
                          library_root=base / "libraries")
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
        code = ui_server.login_code(name)  # one-time: each page needs its own
        page.goto(f"{ui_server.url}/#login={code}")
        page.wait_for_selector("#logout:not([hidden])")
        if route:
            page.goto(f"{ui_server.url}/#/{route}")
            page.wait_for_selector(f"main[data-page='{route}']")
        return page

    yield _open
    for ctx in contexts:
        ctx.close()


N_BLENDS = 10


def _effort(fragment_id: int) -> dict[str, float]:
    """A deterministic, spread-out label for a seed fragment."""
    return {
        "flow": round(((fragment_id * 7) % 13) / 2 - 3, 1),
        "weight": round(((fragment_id * 5) % 13) / 2 - 3, 1),
        "time": round(((fragment_id * 3) % 13) / 2 - 3, 1),
    }


@pytest.fixture(scope="session")
def trained_model(ui_server) -> dict:
    """Test setup through the API: matching, blends, expert labels on seeds and blends, a model.

    The labels of a blend interpolate its seeds' labels by α (clipped to [-3, 3]), as a
    consistent annotator would; the browser part of the test starts after this.
    """
    with ui_server.api("admin") as admin, ui_server.api("annotator") as annotator:
        ui_server.wait_job(admin.post("/matching", json={"n_clusters": None}).json())
        job = admin.post("/blends/generate", json={"count": N_BLENDS, "alpha_min": -0.25,
                                                   "alpha_max": 1.25, "seed": 0}).json()
        ui_server.wait_job(job)
        blends = admin.get("/blends", params={"limit": 500}).json()["items"]
        assert len(blends) >= 6, blends
        seeds = {f for b in blends for f in (b["fragment_i"], b["fragment_j"])}
        for f in seeds:
            body = {"item_type": "fragment", "item_id": f, **_effort(f)}
            r = annotator.post("/labels", json=body)
            assert r.status_code in (200, 201), r.text
        for b in blends:
            ei, ej, a = _effort(b["fragment_i"]), _effort(b["fragment_j"]), b["alpha"]
            values = {k: max(-3.0, min(3.0, (1 - a) * ei[k] + a * ej[k])) for k in ei}
            r = annotator.post("/labels", json={"item_type": "blend", "item_id": b["id"], **values})
            assert r.status_code in (200, 201), r.text
        job = ui_server.wait_job(admin.post("/models/train", json={"kind": "ridge"}).json())
        models = admin.get("/models").json()["items"]
        assert models, job
        if not any(m["active"] for m in models):
            r = admin.post(f"/models/{models[0]['id']}/activate")
            assert r.status_code == 200, r.text
        return next(m for m in admin.get("/models").json()["items"] if m["active"])
