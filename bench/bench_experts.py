"""100 experts labelling at their own pace against PostgreSQL, through the real HTTP service.

The project's latency target (issue 17): 100 simulated experts, each pausing for an
exponentially distributed time of mean 3 s while they watch a clip, against PostgreSQL:
p95 of *next item* and of *submit* under 25 ms.

The script creates a temporary PostgreSQL database on ``--admin-url`` (dropped at the end),
migrates it, adds an admin, ``--experts`` experts and ``--items`` fragments (every item
scored, as after a model activation, unless ``--unscored``), then for each of ``--rounds``
rounds and each web server process count of ``--processes`` in turn (default 1 and 2, so the
single-process server is the peer of ``motionstyle serve --processes 2`` in the same run,
interleaved) starts ``uvicorn`` on 127.0.0.1 on a free port (no job worker, no demo) and
runs, in this process, one asyncio task per expert on its own keep-alive connection for
``--seconds``:

    GET /labels/next (timed)  ->  pause ~ Exp(mean --think-s)  ->  POST /labels (timed)

then straight to the next item, as the labelling page does after a submit. The experts use
:mod:`bench.raw_http` (about 0.4 ms of client CPU per request; ``--client httpx`` took 4-6 ms
on the same cores as the server). Each expert
starts after its own exponential pause, so they do not act in step. It prints p50/p95/p99
of both requests, the request rate, the server's CPU per request (``/proc``) and the load
average before and after. A second, separate figure is the closed-loop throughput: the same
service driven by ``--closed-clients`` experts without pauses for ``--closed-seconds``,
reported as requests per second per core of server CPU (1000 / server CPU ms per request)
and per machine core. It is not a target; on this machine the clients and PostgreSQL share
the server's two cores.

The peer, measured in the same run with the same experts and pacing (``--floor-seconds``):
``GET /healthz`` (no database) and ``GET /api/v1/auth/me`` (the token and user lookups
every labelling request also makes). What they cost is what any request costs on the
machine as loaded at that moment; the labelling requests cannot be faster.

Run: ``.venv/bin/python -m bench.bench_experts [--seconds 60] [--processes 1,2] [--rounds 2]``.
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import json
import os
import random
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

REPO_ROOT = Path(__file__).resolve().parent.parent
if str(REPO_ROOT) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(REPO_ROOT))

from bench.bench_api import (  # noqa: E402
    _free_port,
    _percentiles,
    _process_cpu_s,
    _seed,
    _start_server,
    _stop_server,
)
from bench.common import print_table  # noqa: E402
from bench.raw_http import RawConnection, RawHTTPError  # noqa: E402

DEFAULT_ADMIN_URL = "postgresql+psycopg://postgres@127.0.0.1:5432/test"
OUT_DIR = REPO_ROOT / "bench" / "out"
TARGET_P95_MS = 25.0


def _score_items(url: str) -> int:
    """Give every item a distinct information score, as a model activation would."""
    import sqlalchemy as sa

    from app.db import build_engine
    from app.tables.labels import LabelQueueItem

    engine = build_engine(url)
    try:
        with engine.begin() as conn:
            keys = list(conn.scalars(sa.select(LabelQueueItem.item_key)))
            rng = random.Random(0)
            conn.execute(
                sa.update(LabelQueueItem)
                .where(LabelQueueItem.item_key == sa.bindparam("key"))
                .values(score=sa.bindparam("score")),
                [{"key": k, "score": rng.random()} for k in keys],
            )
            conn.exec_driver_sql("ANALYZE")
    finally:
        engine.dispose()
    return len(keys)


class _HttpxConnection:
    """The same interface as :class:`bench.raw_http.RawConnection`, through httpx (the
    client the bench used before; ``--client httpx`` measures what it adds)."""

    def __init__(self, host: str, port: int, headers: dict[str, str]) -> None:
        import httpx

        self._http = httpx.AsyncClient(base_url=f"http://{host}:{port}", headers=headers,
                                       timeout=60)

    async def __aenter__(self) -> _HttpxConnection:
        return self

    async def __aexit__(self, *_exc: object) -> None:
        await self._http.aclose()

    async def request(self, method: str, path: str, body: Any = None) -> tuple[int, Any]:
        import httpx

        try:
            r = await self._http.request(method, path, json=body)
        except httpx.TransportError as exc:
            raise RawHTTPError(type(exc).__name__) from exc
        return r.status_code, (r.json() if r.content else None)


CLIENTS = {"raw": RawConnection, "httpx": _HttpxConnection}


async def _timed(http, method: str, path: str, body: Any, samples: list[float],
                 errors: list[str], name: str) -> Any:
    """One timed request: its latency goes to ``samples``; the JSON body when it is a 2xx
    answer, else None (the failure goes to ``errors``)."""
    t0 = time.perf_counter()
    try:
        status, data = await http.request(method, path, body)
    except RawHTTPError as exc:
        errors.append(f"{name} {exc}")
        return None
    samples.append((time.perf_counter() - t0) * 1000)
    if status not in (200, 201):
        errors.append(f"{name} {status}")
        return None
    return data


async def _expert(conn, stop_at: float, think_s: float, seed: int,
                  out: dict[str, list[float]], errors: list[str]) -> None:
    """One expert: next, watch, submit, until ``stop_at``; ``think_s`` 0 is a closed loop."""
    rng = random.Random(seed)
    async with conn as http:
        await http.request("GET", "/readyz")  # untimed: opens the keep-alive connection
        if think_s > 0:
            await asyncio.sleep(rng.expovariate(1.0 / think_s))
        while time.monotonic() < stop_at:
            data = await _timed(http, "GET", "/api/v1/labels/next", None, out["next"], errors,
                                "next")
            if data is None:
                if think_s > 0:
                    await asyncio.sleep(rng.expovariate(1.0 / think_s))
                continue
            item = data["item"]
            if think_s > 0:  # watching the clip
                await asyncio.sleep(rng.expovariate(1.0 / think_s))
            if time.monotonic() >= stop_at:
                break
            body = {**item, "flow": rng.uniform(-3, 3), "weight": rng.uniform(-3, 3),
                    "time": rng.uniform(-3, 3), "time_spent_s": 3.0}
            await _timed(http, "POST", "/api/v1/labels", body, out["submit"], errors, "submit")


async def _floor_expert(conn, stop_at: float, think_s: float, seed: int,
                        out: dict[str, list[float]], errors: list[str]) -> None:
    """The same pacing, two requests that do no labelling: ``/healthz`` (no database) and
    ``/api/v1/auth/me`` (authenticated: the token and the user read)."""
    rng = random.Random(seed)
    async with conn as http:
        await http.request("GET", "/readyz")
        await asyncio.sleep(rng.expovariate(1.0 / think_s))
        while time.monotonic() < stop_at:
            for name, path in (("next", "/healthz"), ("submit", "/api/v1/auth/me")):
                await _timed(http, "GET", path, None, out[name], errors, path)
            await asyncio.sleep(rng.expovariate(1.0 / think_s))


def _run(port: int, tokens: list[str], seconds: float, think_s: float,
         server_pid: int, client=_expert, connection: str = "raw") -> dict[str, Any]:
    out: dict[str, list[float]] = {"next": [], "submit": []}
    errors: list[str] = []
    gc.collect()
    gc.freeze()  # this process imported the app to seed; a full collection would pause it

    async def run_all() -> None:
        stop_at = time.monotonic() + seconds
        await asyncio.gather(*(
            client(CLIENTS[connection]("127.0.0.1", port, {"Authorization": f"Bearer {tok}"}),
                   stop_at, think_s, i, out, errors)
            for i, tok in enumerate(tokens)
        ))

    load_before = os.getloadavg()
    cpu0, client0 = _process_cpu_s(server_pid), time.process_time()
    t0 = time.perf_counter()
    asyncio.run(run_all())
    wall = time.perf_counter() - t0
    server_cpu = _process_cpu_s(server_pid) - cpu0
    client_cpu = time.process_time() - client0
    n = len(out["next"]) + len(out["submit"])
    return {
        "experts": len(tokens), "think_s": think_s, "client": connection, "seconds": wall,
        "requests": n, "requests_per_s": n / wall, "labels": len(out["submit"]),
        "server_cpu_ms_per_request": 1000.0 * server_cpu / max(n, 1),
        "client_cpu_ms_per_request": 1000.0 * client_cpu / max(n, 1),
        "errors": len(errors), "error_kinds": sorted(set(errors))[:5],
        "next": _percentiles(out["next"]), "submit": _percentiles(out["submit"]),
        "load_before": load_before, "load_after": os.getloadavg(),
    }


def _measure(url: str, tokens: list[str], args: argparse.Namespace,
             processes: int) -> dict[str, Any]:
    """One server with ``processes`` web server processes: warm-up, the paced experts, the
    floor, the closed loop; then the server is stopped."""
    with tempfile.TemporaryDirectory(prefix="ms-bench-") as tmp:
        port = _free_port()
        # experts pause up to tens of seconds: keep their connections open meanwhile
        proc = _start_server(url, port, Path(tmp), keep_alive_s=120,
                             switch_interval_s=args.switch_interval_s, processes=processes)
        try:
            # warm-up: open the server's pool connections and get each to prepare the
            # labelling statements (psycopg prepares a statement on its fifth use on a
            # connection; until then PostgreSQL plans it on every call)
            _run(port, tokens[:20], 8.0, 0.0, proc.pid, connection=args.client)
            print(f"{processes} process(es): {args.experts} experts, mean pause "
                  f"{args.think_s:g} s, {args.seconds:g} s ...", flush=True)
            paced = _run(port, tokens[:args.experts], args.seconds, args.think_s, proc.pid,
                         connection=args.client)
            floor = None
            if args.floor_seconds > 0:
                floor = _run(port, tokens[:args.experts], args.floor_seconds, args.think_s,
                             proc.pid, client=_floor_expert, connection=args.client)
            closed = _run(port, tokens[-args.closed_clients:], args.closed_seconds, 0.0,
                          proc.pid, connection=args.client)
        finally:
            _stop_server(proc)
    return {"processes": processes, "paced": paced, "floor": floor, "closed": closed}


def _ms(p: dict, k: str) -> str:
    return f"{p.get(k, 0):.1f}"


def _print_results(runs: list[dict[str, Any]], args: argparse.Namespace) -> None:
    rows = []
    for run in runs:
        tag = f"{run['round']}/{run['processes']}"
        loads = [("paced", run["paced"]), ("closed loop", run["closed"])]
        for name, r in loads:
            for ep in ("next", "submit"):
                p = r[ep]
                rows.append([tag, name, ep, f"{p.get('n', 0)}", _ms(p, "p50"), _ms(p, "p95"),
                             _ms(p, "p99")])
        if run["floor"] is not None:  # the peer: what any request costs under the same load
            for ep, label in (("next", "GET /healthz"), ("submit", "GET /auth/me")):
                p = run["floor"][ep]
                rows.append([tag, "paced floor", label, f"{p.get('n', 0)}", _ms(p, "p50"),
                             _ms(p, "p95"), _ms(p, "p99")])
    print_table(["round/processes", "load", "request", "n", "p50 ms", "p95 ms", "p99 ms"],
                rows, title=(f"labelling through HTTP, PostgreSQL, {args.items:,} items, "
                             f"{'unscored' if args.unscored else 'scored'}; runs in the "
                             "order made"))
    cores = os.cpu_count() or 1
    print_table(
        ["round/processes", "run", "experts", "req/s", "labels/s", "server CPU ms/req",
         "client CPU ms/req", "errors", "load avg before", "after"],
        [[f"{run['round']}/{run['processes']}", name, r["experts"],
          f"{r['requests_per_s']:.1f}", f"{r['labels'] / r['seconds']:.1f}",
          f"{r['server_cpu_ms_per_request']:.2f}", f"{r['client_cpu_ms_per_request']:.2f}",
          r["errors"], " ".join(f"{x:.1f}" for x in r["load_before"]),
          " ".join(f"{x:.1f}" for x in r["load_after"])]
         for run in runs
         for name, r in (("paced", run["paced"]), ("paced floor", run["floor"]),
                         ("closed loop", run["closed"]))
         if r is not None],
        title="rates and costs",
    )
    for processes in args.processes:
        mine = [run for run in runs if run["processes"] == processes]
        closed = [run["closed"] for run in mine]
        rate = np.mean([c["requests_per_s"] for c in closed])
        per_core = np.mean([1000.0 / max(c["server_cpu_ms_per_request"], 1e-9)
                            for c in closed])
        worst = [max(run["paced"]["next"].get("p95", 0), run["paced"]["submit"].get("p95", 0))
                 for run in mine]
        verdict = "meets" if max(worst) < TARGET_P95_MS else "misses"
        print(f"{processes} process(es): paced p95 (worse of next and submit) "
              f"{', '.join(f'{w:.1f}' for w in worst)} ms in {len(mine)} round(s): {verdict} "
              f"the {TARGET_P95_MS:g} ms target; closed-loop throughput (not a target) "
              f"{rate:.0f} req/s on {cores} shared cores = {rate / cores:.0f} per machine "
              f"core, {per_core:.0f} per core of server CPU")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench.bench_experts",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--experts", type=int, default=100)
    parser.add_argument("--think-s", type=float, default=3.0, help="mean pause per clip")
    parser.add_argument("--seconds", type=float, default=60.0, help="paced run length")
    parser.add_argument("--items", type=int, default=20_000, help="fragments to label")
    parser.add_argument("--unscored", action="store_true",
                        help="leave every information score at 0 (no active model)")
    parser.add_argument("--floor-seconds", type=float, default=20.0,
                        help="paced run on /healthz and /auth/me, the peer (0: skip)")
    parser.add_argument("--switch-interval-s", type=float, default=None,
                        help="the server's sys.setswitchinterval (default: Python's 5 ms); "
                        "single-process servers only")
    parser.add_argument("--closed-clients", type=int, default=10)
    parser.add_argument("--closed-seconds", type=float, default=15.0)
    parser.add_argument("--processes", type=lambda v: [int(x) for x in v.split(",")],
                        default=[1, 2], help="web server processes to compare, interleaved "
                        "(comma-separated; default 1,2: the peer and `serve --processes 2`)")
    parser.add_argument("--rounds", type=int, default=2,
                        help="rounds of the interleaved comparison")
    parser.add_argument("--admin-url", default=DEFAULT_ADMIN_URL)
    parser.add_argument("--client", choices=sorted(CLIENTS), default="raw",
                        help="the experts' HTTP client (raw: bench.raw_http; httpx: a general "
                        "client, 4-6 ms of CPU per request on this machine)")
    args = parser.parse_args(argv)

    from tests.dbfixtures import create_postgres_database, drop_postgres_database

    url = create_postgres_database(args.admin_url)
    runs: list[dict[str, Any]] = []
    try:
        tokens = _seed(url, max(args.experts, args.closed_clients), args.items)
        if not args.unscored:
            _score_items(url)
        for round_ in range(1, args.rounds + 1):
            for processes in args.processes:
                runs.append({"round": round_, **_measure(url, tokens, args, processes)})
    finally:
        drop_postgres_database(args.admin_url, url)
    _print_results(runs, args)
    OUT_DIR.mkdir(parents=True, exist_ok=True)
    (OUT_DIR / "bench_experts.json").write_text(
        json.dumps({"runs": runs, "items": args.items}, indent=2)
    )
    return 0 if not any(run[k]["errors"] for run in runs for k in ("paced", "closed")) else 1


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
