"""Labelling API benchmark: next-item and label-submission latency and throughput.

Run ``.venv/bin/python bench/bench_api.py`` (``--help`` for options). For each database
(SQLite in a temporary directory; PostgreSQL in a uniquely named temporary database on the
server of ``--admin-url``, dropped at the end) the script migrates an empty database, adds
one admin, ``max(--clients)`` experts and ``--items`` fragments, starts ``uvicorn`` on
127.0.0.1 on a free port (one process, no in-process worker, no demo), and then, for each
client count, runs that many asyncio clients (one expert each, keep-alive HTTP; asyncio
rather than threads, whose GIL convoy inflated client-side latency at 50) for ``--seconds``:
each iteration is ``GET /api/v1/labels/next`` followed by ``POST /api/v1/labels`` for that
item (a revision of a random item once the expert's queue is empty; an expert who emptied
their queue in an earlier level first reads their labels once, untimed). It reports
p50/p95/p99 latency per endpoint, requests per second, the server process's CPU time per
request (from ``/proc``; less sensitive to other load than latency) and errors, and writes
JSON to ``bench/out/bench_api.json``.

``--think-ms`` adds a pause of that mean after each label (exponentially distributed), so
the clients model experts at a given pace instead of saturating the server.

The clients run on the same machine as the server, so on a small or busy machine the
figures include client overhead and contention; report them as measured.
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import json
import os
import random
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

REPO_ROOT = Path(__file__).resolve().parent.parent
if str(REPO_ROOT) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(REPO_ROOT))

DEFAULT_ADMIN_URL = "postgresql+psycopg://postgres@127.0.0.1:5432/test"
OUT_DIR = REPO_ROOT / "bench" / "out"
TARGET_P95_MS = 25.0
TARGET_CLIENTS = 10


BENCH_SECRET_KEY = "bench-secret-key-not-for-production-0123456789"  # keys the tokens


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _seed(url: str, n_experts: int, n_items: int) -> list[str]:
    """Migrate, add users and fragments; return the experts' tokens."""
    from app.db import build_engine, build_session_factory
    from app.migrate import migrate
    from app.services.project import get_project_settings
    from app.services.takes import create_take
    from app.services.users import create_user
    from app.tables import Fragment
    from tests.factories import tiny_bvh

    migrate(url)
    engine = build_engine(url)
    try:
        with build_session_factory(engine)() as session:
            create_user(session, "bench-admin", "admin", secret=BENCH_SECRET_KEY)
            get_project_settings(session)  # the settings row exists, as after any first use
            tokens = [
                create_user(session, f"bench-expert{i}", "expert", secret=BENCH_SECRET_KEY)[1]
                for i in range(n_experts)
            ]
            take = create_take(session, tiny_bvh(120).encode(), name="bench")
            rng = random.Random(0)
            for i in range(n_items):
                start = rng.randrange(0, 100)
                session.add(
                    Fragment(take_id=take.id, start=start, end=start + 20, action=f"a{i % 5}",
                             cluster=i % 5)
                )
            session.commit()
    finally:
        engine.dispose()
    return tokens


def _start_server(
    url: str, port: int, var_dir: Path, *, keep_alive_s: float | None = None,
    switch_interval_s: float | None = None, processes: int = 1,
) -> subprocess.Popen:
    """``keep_alive_s``: uvicorn's idle keep-alive timeout (its default, 5 s, closes the
    connection of a client pausing longer; the client's next request may then meet the
    closed socket). ``switch_interval_s``: the server's ``sys.setswitchinterval`` (Python's
    default 5 ms is how long a thread back from a database round trip may wait for the GIL
    while another request's thread runs Python code). ``processes``: web server processes
    (uvicorn ``--workers``, as ``motionstyle serve --processes``)."""
    env = {
        **os.environ,
        "MOTIONSTYLE_DATABASE_URL": url,
        "MOTIONSTYLE_IN_PROCESS_WORKER": "false",
        "MOTIONSTYLE_SEED_DEMO": "false",
        "MOTIONSTYLE_VAR_DIR": str(var_dir),
        "MOTIONSTYLE_ENVIRONMENT": "test",
        "MOTIONSTYLE_SECRET_KEY": BENCH_SECRET_KEY,
    }
    launcher = ["-m", "uvicorn"]
    if switch_interval_s is not None and processes > 1:
        # the launcher sets it in uvicorn's parent only; spawned processes start afresh
        raise ValueError("switch_interval_s applies to a single-process server only")
    if switch_interval_s is not None:
        launcher = ["-c", f"import sys; sys.setswitchinterval({switch_interval_s!r}); "
                    "from uvicorn.main import main; main()"]
    cmd = [
        sys.executable, *launcher, "app.main:create_app", "--factory",
        "--host", "127.0.0.1", "--port", str(port), "--log-level", "warning", "--no-access-log",
    ]
    if keep_alive_s is not None:
        cmd += ["--timeout-keep-alive", f"{keep_alive_s:g}"]
    if processes > 1:
        cmd += ["--workers", str(processes)]
    proc = subprocess.Popen(cmd, cwd=REPO_ROOT, env=env)
    import httpx

    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"the server exited with {proc.returncode}")
        try:
            if httpx.get(f"http://127.0.0.1:{port}/readyz", timeout=1).status_code == 200:
                return proc
        except httpx.HTTPError:
            pass
        time.sleep(0.2)
    proc.terminate()
    raise RuntimeError("the server did not become ready within 60 s")


async def _client_loop(base: str, token: str, stop_at: float, out: dict[str, list],
                       errors: list, seed: int, think_s: float = 0.0) -> None:
    """One expert: next item, then label it, until ``stop_at`` (monotonic seconds).

    ``think_s`` > 0 pauses after each label for an exponentially distributed time of that
    mean (an expert watching the next clip), and once before the first request;
    0 is a closed loop that measures the server at saturation. The connection is opened
    with an untimed request first: in a first run the ten clients' simultaneous first
    requests (connection set-up and the server's first use of each statement) were the
    slowest 10 of about 600 and so made the p99.
    """
    import httpx

    rng = random.Random(seed)
    headers = {"Authorization": f"Bearer {token}"}
    labelled: list[int] = []
    async with httpx.AsyncClient(base_url=base, headers=headers, timeout=60) as http:
        # untimed: open the keep-alive connection; paced experts then start at random
        # moments, as they would, instead of all firing their first request at once
        await http.get("/readyz")
        if think_s > 0:
            await asyncio.sleep(rng.expovariate(1.0 / think_s))
        while time.monotonic() < stop_at:
            t0 = time.perf_counter()
            r = await http.get("/api/v1/labels/next")
            out["next"].append((time.perf_counter() - t0) * 1000)
            if r.status_code == 204 and not labelled:
                # the expert finished their queue in an earlier level: revise their labels
                mine = await http.get("/api/v1/labels", params={"limit": 500})
                if mine.status_code == 200:
                    labelled = [lb["item_id"] for lb in mine.json()["items"]]
            if r.status_code == 200:
                item_id = r.json()["item"]["item_id"]
            elif r.status_code == 204 and labelled:
                item_id = rng.choice(labelled)
            else:
                errors.append(f"next {r.status_code}")
                continue
            body = {"item_type": "fragment", "item_id": item_id,
                    "flow": rng.uniform(-3, 3), "weight": rng.uniform(-3, 3),
                    "time": rng.uniform(-3, 3), "time_spent_s": 1.0}
            t0 = time.perf_counter()
            r = await http.post("/api/v1/labels", json=body)
            out["post"].append((time.perf_counter() - t0) * 1000)
            if r.status_code not in (200, 201):
                errors.append(f"post {r.status_code}")
            else:
                labelled.append(item_id)
            if think_s > 0:  # exponential pauses: the experts do not act in lock-step
                await asyncio.sleep(rng.expovariate(1.0 / think_s))


def _stop_server(proc: subprocess.Popen) -> None:
    """Stop a server of :func:`_start_server` (killed after 20 s)."""
    proc.terminate()
    try:
        proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()


def _process_cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process and its living children, e.g. the processes
    of a multi-process server (Linux ``/proc``; 0 elsewhere)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        children = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    except OSError:
        return 0.0
    own = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return own + sum(_process_cpu_s(int(child)) for child in children)


def _percentiles(ms: list[float]) -> dict[str, float]:
    if not ms:
        return {"n": 0}
    a = np.asarray(ms)
    return {"n": int(a.size), "p50": float(np.percentile(a, 50)),
            "p95": float(np.percentile(a, 95)), "p99": float(np.percentile(a, 99))}


def _run_level(
    base: str, tokens: list[str], clients: int, seconds: float, server_pid: int,
    think_s: float = 0.0,
) -> dict[str, Any]:
    """``clients`` concurrent experts (asyncio tasks, one keep-alive connection each) for
    ``seconds``; latencies, throughput and the server's CPU time per request."""
    out: dict[str, list] = {"next": [], "post": []}
    errors: list[str] = []
    # This process imported the app (numpy, numba, scikit-learn) to seed the database; a
    # full collection of that heap pauses it for 100-150 ms, which the clients would
    # otherwise record as request latency.
    gc.collect()
    gc.freeze()

    async def run_all() -> None:
        stop_at = time.monotonic() + seconds
        await asyncio.gather(
            *(
                _client_loop(base, tokens[i], stop_at, out, errors, i, think_s)
                for i in range(clients)
            )
        )

    cpu_before = _process_cpu_s(server_pid)
    started = time.perf_counter()
    asyncio.run(run_all())
    wall = time.perf_counter() - started
    server_cpu_s = _process_cpu_s(server_pid) - cpu_before
    n_requests = len(out["next"]) + len(out["post"])
    return {
        "clients": clients,
        "think_ms": 1000.0 * think_s,
        "seconds": wall,
        "requests_per_s": n_requests / wall,
        "labels_per_s": len(out["post"]) / wall,
        "server_cpu_ms_per_request": 1000.0 * server_cpu_s / max(n_requests, 1),
        "errors": len(errors),
        "error_kinds": sorted(set(errors))[:5],
        "next": _percentiles(out["next"]),
        "post": _percentiles(out["post"]),
    }


def _bench_backend(name: str, url: str, args, var_dir: Path) -> list[dict[str, Any]]:
    tokens = _seed(url, max(args.clients), args.items)
    port = _free_port()
    proc = _start_server(url, port, var_dir)
    results = []
    try:
        base = f"http://127.0.0.1:{port}"
        _run_level(base, tokens[:1], 1, min(1.0, args.seconds), proc.pid)  # warm-up
        for clients in args.clients:
            level = _run_level(
                base, tokens, clients, args.seconds, proc.pid, args.think_ms / 1000.0
            )
            res = {"database": name, **level}
            results.append(res)
            print(_format_row(res), flush=True)
    finally:
        _stop_server(proc)
    return results


def _format_row(r: dict[str, Any]) -> str:
    def f(p: dict) -> str:
        return f"{p.get('p50', 0):6.1f} {p.get('p95', 0):6.1f} {p.get('p99', 0):6.1f}"

    return (f"{r['database']:<10} {r['clients']:>3}  next {f(r['next'])}  post {f(r['post'])}"
            f"  {r['requests_per_s']:7.1f} req/s  {r['labels_per_s']:6.1f} labels/s"
            f"  server CPU {r['server_cpu_ms_per_request']:.2f} ms/req  errors {r['errors']}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clients", type=int, nargs="+", default=[1, 10, 50])
    parser.add_argument("--seconds", type=float, default=5.0, help="per client count")
    parser.add_argument("--items", type=int, default=500, help="fragments to label")
    parser.add_argument("--think-ms", type=float, default=0.0,
                        help="pause after each label (0: closed loop, the server saturated)")
    parser.add_argument("--databases", nargs="+", default=["sqlite", "postgres"],
                        choices=["sqlite", "postgres"])
    parser.add_argument("--admin-url", default=DEFAULT_ADMIN_URL,
                        help="PostgreSQL server on which a temporary database is created")
    args = parser.parse_args(argv)
    print("database   clients  next p50/p95/p99 ms    post p50/p95/p99 ms", flush=True)
    results: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="ms-bench-") as tmp:
        tmp_path = Path(tmp)
        if "sqlite" in args.databases:
            url = f"sqlite:///{tmp_path / 'bench.db'}"
            results += _bench_backend("sqlite", url, args, tmp_path)
        if "postgres" in args.databases:
            from tests.dbfixtures import create_postgres_database, drop_postgres_database

            url = create_postgres_database(args.admin_url)
            try:
                results += _bench_backend("postgres", url, args, tmp_path)
            finally:
                drop_postgres_database(args.admin_url, url)
    OUT_DIR.mkdir(parents=True, exist_ok=True)
    (OUT_DIR / "bench_api.json").write_text(json.dumps(results, indent=2))
    ok = True
    for r in results:
        if r["errors"]:
            ok = False
        if r["clients"] == TARGET_CLIENTS:
            worst = max(r["next"].get("p95", 0), r["post"].get("p95", 0))
            verdict = "meets" if worst < TARGET_P95_MS else "misses"
            mode = f"think {r['think_ms']:g} ms" if r["think_ms"] else "closed loop"
            print(f"{r['database']}: p95 at {TARGET_CLIENTS} clients ({mode}) {worst:.1f} ms "
                  f"{verdict} the {TARGET_P95_MS:g} ms target")
    return 0 if ok else 1


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
