"""Job-queue benchmark on PostgreSQL: throughput, claim latency, chunked speed-up, transfer time.

Run ``.venv/bin/python bench/bench_queue.py`` (``--help`` for options). Everything happens in a
uniquely named temporary database on the server of ``--admin-url`` (default: the test server),
dropped at the end. Stages:

1. **Queue**: N no-op jobs drained by 1, 2 and 4 worker processes (started and idle before the
   jobs arrive): jobs/s, and the latency of each successful claim (one ``UPDATE ... WHERE id =
   (SELECT ... FOR UPDATE SKIP LOCKED) RETURNING``) measured inside the workers.
2. **Chunked job**: content matching (all-pairs SSD) of F fragments cut from the Bandai Namco
   takes, split by ``matching.run`` into ``matching.ssd_rows`` child jobs, wall time from the
   request to the parent's success with 1, 2 and 4 worker processes.
   Also a **sleep stand-in** (clearly not ML work): a parent fanning out C children that
   each sleep S seconds, which shows the queue's scale-out without competing for CPU.
3. **Wake-up**: request -> result of a no-op job with one idle worker, woken by the enqueue
   (PostgreSQL LISTEN/NOTIFY in a worker process; the in-process event of ``motionstyle
   serve`` on SQLite) against polling every ``worker_poll_interval_s`` only
   (``MOTIONSTYLE_WORKER_WAKEUP=false``, the code before). Both are measured in the same run,
   interleaved in rounds (ABBA), each request at a random moment of the poll period.
4. **Transfer**: blends with estimated Effort and a ridge model are built on those fragments,
   then a 20-second input (the first 600 frames of a 30 fps take) is restyled; the time from
   ``create_transfer`` to the job's success with one idle worker process, polling only and
   woken by NOTIFY, interleaved; each new worker's first transfer (kernels, model, and the
   transfer database it then keeps) is reported beside the timed one.

Bounded: every wait has a timeout. Figures depend on the machine's load; report them as
measured.
"""

from __future__ import annotations

import argparse
import logging
import multiprocessing
import statistics
import sys
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import sqlalchemy as sa
from sqlalchemy.engine import make_url

REPO_ROOT = Path(__file__).resolve().parent.parent
if str(REPO_ROOT) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(REPO_ROOT))

from app.db import build_engine, build_session_factory  # noqa: E402
from app.migrate import migrate  # noqa: E402
from app.services.jobs import claim_next  # noqa: E402
from app.settings import Settings  # noqa: E402
from app.tables import Job, User, WorkerHeartbeat  # noqa: E402
from worker.loop import Worker  # noqa: E402
from worker.pool import run_worker_process, settings_values  # noqa: E402

logger = logging.getLogger("bench_queue")

DEFAULT_ADMIN_URL = "postgresql+psycopg://postgres@127.0.0.1:5432/test"
BANDAI_DIR = REPO_ROOT.parent / "shared" / "data" / "bandai-namco-1" / "data"
TRANSFER_INPUT = "dataset-1_dance-short_normal_001.bvh"
SPAWN = multiprocessing.get_context("spawn")
WAIT_S = 600.0
# how worker processes import this file's tasks (as a script its directory is on sys.path)
_MODULE = __spec__.name if __spec__ is not None else Path(__file__).stem
BENCH_TASKS = {"bench.fanout": f"{_MODULE}:fanout", "bench.sleep": f"{_MODULE}:sleep_chunk"}


def fanout(ctx, payload: dict) -> dict:
    """Sleep stand-in parent: ``n`` children of ``sleep_s`` seconds each."""
    from app.services.job_types import WAIT_FOR_CHILDREN

    if not ctx.resumed:
        ctx.spawn_children(
            "bench.sleep", [{"sleep_s": payload["sleep_s"]} for _ in range(payload["n"])]
        )
        return WAIT_FOR_CHILDREN
    return {"children": len(ctx.children_results())}


def sleep_chunk(ctx, payload: dict) -> dict:
    time.sleep(float(payload["sleep_s"]))
    return {"slept_s": payload["sleep_s"]}


# --------------------------------------------------------------------------- database


@contextmanager
def temporary_database(admin_url: str) -> Iterator[str]:
    """CREATE a uniquely named database, migrate it, yield its URL, DROP it."""
    name = f"ms_bench_{uuid.uuid4().hex[:10]}"
    admin = sa.create_engine(admin_url, isolation_level="AUTOCOMMIT")
    with admin.connect() as conn:
        conn.execute(sa.text(f'CREATE DATABASE "{name}"'))
    url = make_url(admin_url).set(database=name).render_as_string(hide_password=False)
    try:
        migrate(url)
        yield url
    finally:
        with admin.connect() as conn:
            conn.execute(sa.text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        admin.dispose()


def wait_for(predicate, timeout_s: float, what: str, poll_s: float = 0.01) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout_s:.0f} s waiting for {what}")
        time.sleep(poll_s)


def count(factory, *conditions) -> int:
    with factory() as s:
        return int(s.scalar(sa.select(sa.func.count()).select_from(Job).where(*conditions)) or 0)


def reset_queue(factory) -> None:
    with factory() as s:
        s.execute(sa.delete(Job))
        s.execute(sa.delete(WorkerHeartbeat))
        s.commit()


# --------------------------------------------------------------------------- worker processes


def _queue_worker(url: str, values: dict, start, stop, out) -> None:
    """Claim and run no-op jobs, timing each claim, until ``stop`` is set."""
    settings = Settings(**{**values, "database_url": url})
    engine = build_engine(url)
    factory = build_session_factory(engine)
    worker = Worker(factory, settings)
    worker.start()
    latencies: list[float] = []
    start.wait()
    while not stop.is_set():
        t = time.perf_counter()
        with factory() as s:
            job = claim_next(s, worker.worker_id, settings.lease_s)
        if job is None:
            time.sleep(0.002)
            continue
        latencies.append(time.perf_counter() - t)
        worker.run_job(job)
    worker.close()
    out.put(latencies)
    engine.dispose()


def _quiet_worker(url: str, values: dict) -> None:
    logging.basicConfig(level=logging.WARNING)
    run_worker_process(url, values, tasks=BENCH_TASKS, with_scheduler=False, grace_s=5.0)


@contextmanager
def worker_processes(url: str, settings: Settings, n: int, factory) -> Iterator[None]:
    """``n`` ordinary worker processes, idle and heart-beating before the block starts."""
    procs = [SPAWN.Process(target=_quiet_worker, args=(url, settings_values(settings)))
             for _ in range(n)]  # fmt: skip
    for p in procs:
        p.start()
    try:

        def ready() -> bool:
            with factory() as s:
                return (
                    s.scalar(
                        sa.select(sa.func.count())
                        .select_from(WorkerHeartbeat)
                        .where(WorkerHeartbeat.state == "idle")
                    )
                    or 0
                ) >= n

        wait_for(ready, 120, f"{n} workers to start", poll_s=0.05)
        yield
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            p.join(30)
            if p.is_alive():
                p.kill()


# --------------------------------------------------------------------------- stage 1: queue


def bench_queue(url: str, settings: Settings, n_jobs: int, workers: list[int]) -> list[dict]:
    factory = build_session_factory(build_engine(url))
    rows = []
    for k in workers:
        reset_queue(factory)
        start, stop, out = SPAWN.Event(), SPAWN.Event(), SPAWN.Queue()
        procs = [
            SPAWN.Process(
                target=_queue_worker, args=(url, settings_values(settings), start, stop, out)
            )
            for _ in range(k)
        ]  # fmt: skip
        for p in procs:
            p.start()
        wait_for(lambda k=k: _n_heartbeats(factory) >= k, 120, f"{k} workers", poll_s=0.05)
        with factory() as s:
            s.execute(
                sa.insert(Job),
                [{"kind": "jobs.noop", "payload": {"echo": i}, "status": "queued",
                  "priority": 0, "max_attempts": 1} for i in range(n_jobs)],
            )  # fmt: skip
            s.commit()
        t0 = time.perf_counter()
        start.set()
        wait_for(lambda: count(factory, Job.status == "succeeded") >= n_jobs, WAIT_S, "the queue")
        elapsed = time.perf_counter() - t0
        stop.set()
        latencies = [x for _ in procs for x in out.get(timeout=60)]
        for p in procs:
            p.join(30)
        runs = count(factory, Job.attempts != 1)
        rows.append(
            {
                "workers": k,
                "jobs": n_jobs,
                "seconds": elapsed,
                "jobs_per_s": n_jobs / elapsed,
                "claim_ms_median": 1e3 * statistics.median(latencies),
                "claim_ms_p95": 1e3 * _quantile(latencies, 0.95),
                "double_or_missed": runs,
            }
        )
        logger.info("queue, %d workers: %.0f jobs/s", k, n_jobs / elapsed)
    return rows


def _n_heartbeats(factory) -> int:
    with factory() as s:
        return int(s.scalar(sa.select(sa.func.count()).select_from(WorkerHeartbeat)) or 0)


def _quantile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(int(q * len(ordered)), len(ordered) - 1)]


# --------------------------------------------------------------------------- stage 2: chunked


def stage_fragments(url: str, n_fragments: int, window: int) -> dict[str, Any]:
    """Store Bandai takes and cut ``n_fragments`` windows of ``window`` frames from them."""
    from app.motion import bvh
    from app.services.estimates import store_estimates
    from app.services.takes import add_take_from_motion
    from app.tables import Fragment

    factory = build_session_factory(build_engine(url))
    files = sorted(p for p in BANDAI_DIR.glob("*.bvh") if p.name != TRANSFER_INPUT)
    made: list[int] = []
    with factory() as s:
        for path in files:
            if len(made) >= n_fragments:
                break
            motion = bvh.parse(path.read_text())
            take = add_take_from_motion(
                s, motion, name=path.stem, performer="bandai", source="upload"
            )
            action = path.stem.split("_")[1]
            for start in range(0, motion.n_frames - window + 1, window):
                if len(made) >= n_fragments:
                    break
                frag = Fragment(take_id=take.id, start=start, end=start + window, action=action)
                s.add(frag)
                s.flush()
                made.append(frag.id)
        store_estimates(s, [("fragment", f) for f in made])
        s.commit()
    return {"fragments": len(made), "window": window}


def bench_chunked(url: str, settings: Settings, workers: list[int]) -> list[dict]:
    import numpy as np

    from app.motion import dtw
    from app.services.matching import enqueue_matching
    from app.tables import ContentMatch

    dtw.ssd(np.zeros((3, 2)), np.zeros((4, 2)))  # compile (or load) the kernels once
    factory = build_session_factory(build_engine(url))
    rows = []
    for k in workers:
        reset_queue(factory)
        with factory() as s:
            s.execute(sa.delete(ContentMatch))
            s.commit()
        with worker_processes(url, settings, k, factory):
            with factory() as s:
                job = enqueue_matching(s, n_clusters=8)
            t0 = time.perf_counter()
            wait_for(
                lambda job_id=job.id: _status(factory, job_id) in ("succeeded", "failed"),
                WAIT_S,
                "matching",
                poll_s=0.05,
            )
            elapsed = time.perf_counter() - t0
        with factory() as s:
            parent = s.get(Job, job.id)
            n_children = count(factory, Job.parent_id == job.id)
            if parent.status != "succeeded":
                raise RuntimeError(f"matching failed: {parent.error_type}: {parent.error}")
        rows.append({"workers": k, "seconds": elapsed, "chunks": n_children})
        logger.info("matching, %d workers: %.1f s", k, elapsed)
    base = rows[0]["seconds"]
    for row in rows:
        row["speedup"] = base / row["seconds"]
    return rows


def bench_fanout(
    url: str, settings: Settings, workers: list[int], n_children: int, sleep_s: float
) -> list[dict]:
    from app.services.jobs import enqueue_job

    factory = build_session_factory(build_engine(url))
    rows = []
    for k in workers:
        reset_queue(factory)
        with worker_processes(url, settings, k, factory):
            with factory() as s:
                job = enqueue_job(s, "bench.fanout", {"n": n_children, "sleep_s": sleep_s})
                s.commit()
            t0 = time.perf_counter()
            wait_for(
                lambda job_id=job.id: _status(factory, job_id) in ("succeeded", "failed"),
                WAIT_S,
                "the fan-out",
                poll_s=0.02,
            )
            elapsed = time.perf_counter() - t0
        if _status(factory, job.id) != "succeeded":
            raise RuntimeError("the sleep fan-out failed")
        rows.append({"workers": k, "seconds": elapsed, "chunks": n_children})
    base = rows[0]["seconds"]
    for row in rows:
        row["speedup"] = base / row["seconds"]
        row["ideal"] = n_children / -(-n_children // row["workers"])  # n / ceil(n / k)
    return rows


def _status(factory, job_id: int) -> str:
    with factory() as s:
        return s.scalar(sa.select(Job.status).where(Job.id == job_id))


# --------------------------------------------------------------------------- stage 3: wake-up


def _noop_latency(factory, settle_s: float, rng) -> tuple[float, float, float]:
    """(client request->result s, enqueue->claim s, enqueue->finish s) of one no-op job."""
    from app.services.jobs import enqueue_job

    time.sleep(rng.uniform(0.0, settle_s))  # a random moment of the worker's poll period
    t0 = time.perf_counter()
    with factory() as s:
        job = enqueue_job(s, "jobs.noop", {})
        s.commit()
        job_id = job.id
    wait_for(lambda: _status(factory, job_id) == "succeeded", 60, "the no-op job", poll_s=0.001)
    client = time.perf_counter() - t0
    with factory() as s:
        done = s.get(Job, job_id)
        claim = (done.started_at - done.created_at).total_seconds()
        finish = (done.finished_at - done.created_at).total_seconds()
    return client, claim, finish


def _latency_rows(samples: dict[str, list[tuple[float, float, float]]], where: str) -> list[dict]:
    rows = []
    for mode, values in samples.items():
        client = [v[0] for v in values]
        rows.append(
            {
                "database": where,
                "mode": mode,
                "jobs": len(values),
                "median_ms": 1e3 * statistics.median(client),
                "p95_ms": 1e3 * _quantile(client, 0.95),
                "max_ms": 1e3 * max(client),
                "claim_ms": 1e3 * statistics.median(v[1] for v in values),
            }
        )
    return rows


def _abba(rounds: int) -> list[bool]:
    order = []
    for r in range(rounds):
        order += [False, True] if r % 2 == 0 else [True, False]
    return order


def bench_wakeup_postgres(url: str, settings: Settings, rounds: int, per_round: int) -> list[dict]:
    import random

    rng = random.Random(0)
    factory = build_session_factory(build_engine(url))
    samples: dict[str, list] = {"polling": [], "LISTEN/NOTIFY": []}
    for wake in _abba(rounds):
        reset_queue(factory)
        mode = settings.model_copy(update={"worker_wakeup": wake})
        with worker_processes(url, mode, 1, factory):
            _noop_latency(factory, 0.0, rng)  # the worker's first claim is out of the way
            for _ in range(per_round):
                samples["LISTEN/NOTIFY" if wake else "polling"].append(
                    _noop_latency(factory, settings.worker_poll_interval_s, rng)
                )
    return _latency_rows(samples, "PostgreSQL, worker process")


def bench_wakeup_sqlite(settings: Settings, rounds: int, per_round: int) -> list[dict]:
    """The in-process worker thread of ``motionstyle serve`` on a temporary SQLite file."""
    import random
    import tempfile
    import threading

    rng = random.Random(1)
    samples: dict[str, list] = {"polling": [], "in-process event": []}
    with tempfile.TemporaryDirectory(prefix="ms-bench-queue-") as tmp:
        url = f"sqlite:///{tmp}/queue.db"
        migrate(url)
        engine = build_engine(url)
        factory = build_session_factory(engine)
        try:
            for wake in _abba(rounds):
                mode = settings.model_copy(update={"worker_wakeup": wake, "database_url": url})
                worker = Worker(factory, mode, in_process=True)
                thread = threading.Thread(target=worker.run_forever, daemon=True)
                thread.start()
                try:
                    _noop_latency(factory, 0.0, rng)
                    for _ in range(per_round):
                        samples["in-process event" if wake else "polling"].append(
                            _noop_latency(factory, settings.worker_poll_interval_s, rng)
                        )
                finally:
                    worker.request_stop()
                    thread.join(30)
        finally:
            engine.dispose()
    return _latency_rows(samples, "SQLite, in-process worker")


# --------------------------------------------------------------------------- stage 4: transfer


def bench_transfer(url: str, settings: Settings, n_blends: int, repeats: int) -> list[dict]:
    from app.motion import bvh
    from app.services.blends import enqueue_blend_generation
    from app.services.takes import add_take_from_motion
    from app.services.training import enqueue_training
    from app.services.transfers import create_transfer
    from worker.loop import drain

    factory = build_session_factory(build_engine(url))
    reset_queue(factory)
    t = time.perf_counter()
    with factory() as s:
        enqueue_blend_generation(s, count=n_blends, seed=0, estimate=True)
    drain(factory, settings)
    with factory() as s:
        enqueue_training(s, kind="ridge")
    drain(factory, settings)
    failed = count(factory, Job.status != "succeeded")
    if failed:
        with factory() as s:
            bad = s.scalars(sa.select(Job).where(Job.status != "succeeded")).first()
            raise RuntimeError(f"preparing the model failed: {bad.kind}: {bad.error}")
    prep_s = time.perf_counter() - t

    motion = bvh.parse((BANDAI_DIR / TRANSFER_INPUT).read_text())
    n_frames = int(round(20.0 * motion.fps))
    with factory() as s:
        take = add_take_from_motion(s, motion.slice(0, n_frames), name="bench-20s", source="upload")
        requester = User(name=f"bench-{uuid.uuid4().hex[:8]}", role="admin")
        s.add(requester)
        s.commit()
        take_id, requester_id = take.id, requester.id
    def one_transfer() -> tuple[float, float, float]:
        t0 = time.perf_counter()
        with factory() as s:
            _, job = create_transfer(
                s, take_id=take_id, target={"flow": 1.5, "weight": -1.0, "time": 0.5},
                user=s.get(User, requester_id),
            )
        wait_for(
            lambda job_id=job.id: _status(factory, job_id) in ("succeeded", "failed"),
            WAIT_S,
            "the transfer",
            poll_s=0.002,
        )
        elapsed = time.perf_counter() - t0
        with factory() as s:
            done = s.get(Job, job.id)
            if done.status != "succeeded":
                raise RuntimeError(f"transfer failed: {done.error_type}: {done.error}")
            claim = (done.started_at - done.created_at).total_seconds()
            return elapsed, (done.finished_at - done.started_at).total_seconds(), claim

    import random

    rng = random.Random(2)
    rows = []
    for i, wake in enumerate(_abba(repeats)):
        mode = settings.model_copy(update={"worker_wakeup": wake})
        with worker_processes(url, mode, 1, factory):
            # the new worker's first transfer: it loads the kernels and the model, and builds
            # the model's transfer database, which it keeps for the next one
            first_s, _, _ = one_transfer()
            time.sleep(rng.uniform(0.0, settings.worker_poll_interval_s))
            elapsed, run_s, claim_s = one_transfer()
        rows.append(
            {
                "run": i + 1,
                "mode": "LISTEN/NOTIFY" if wake else "polling",
                "input_s": n_frames / motion.fps,
                "first_s": first_s,
                "request_to_result_s": elapsed,
                "job_run_s": run_s,
                "claim_ms": 1e3 * claim_s,
                "prepare_s": prep_s,
            }
        )
        logger.info("transfer %d (%s): %.2f s", i + 1, rows[-1]["mode"], elapsed)
    return rows


# --------------------------------------------------------------------------- report


def table(title: str, rows: list[dict], columns: list[tuple[str, str, str]]) -> str:
    head = [label for label, _, _ in columns]
    body = [[format(row[key], fmt) for _, key, fmt in columns] for row in rows]
    widths = [max(len(h), *(len(r[i]) for r in body)) for i, h in enumerate(head)]
    out = [title, "  ".join(h.rjust(w) for h, w in zip(head, widths, strict=True))]
    out += ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in body]
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--admin-url", default=DEFAULT_ADMIN_URL, help="PostgreSQL server URL")
    parser.add_argument("--workers", default="1,2,4", help="worker process counts")
    parser.add_argument("--jobs", type=int, default=400, help="no-op jobs per queue run")
    parser.add_argument("--fragments", type=int, default=250, help="fragments to match")
    parser.add_argument("--window", type=int, default=40, help="frames per fragment")
    parser.add_argument("--blends", type=int, default=40, help="blends for the transfer model")
    parser.add_argument("--transfers", type=int, default=4, help="timed transfer runs (ABBA)")
    parser.add_argument("--children", type=int, default=8, help="sleep stand-in children")
    parser.add_argument("--sleep", type=float, default=1.0, help="seconds per stand-in child")
    parser.add_argument("--wakeup-rounds", type=int, default=4, help="ABBA rounds of wake-up")
    parser.add_argument("--wakeup-jobs", type=int, default=10, help="no-op jobs per round")
    parser.add_argument("--skip", default="", help="comma list of stages to skip")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    for name in ("worker", "app", "alembic"):
        logging.getLogger(name).setLevel(logging.WARNING)
    workers = [int(w) for w in args.workers.split(",")]
    skip = set(filter(None, args.skip.split(",")))
    settings = Settings(environment="test", in_process_worker=False, seed_demo=False,
                        retrain_interval_s=0)  # fmt: skip
    report = []
    with temporary_database(args.admin_url) as url:
        if "queue" not in skip:
            rows = bench_queue(url, settings, args.jobs, workers)
            report.append(table(
                f"Queue: {args.jobs} no-op jobs on PostgreSQL",
                rows,
                [("workers", "workers", "d"), ("seconds", "seconds", ".2f"),
                 ("jobs/s", "jobs_per_s", ".0f"), ("claim ms median", "claim_ms_median", ".2f"),
                 ("claim ms p95", "claim_ms_p95", ".2f"), ("re-runs", "double_or_missed", "d")],
            ))  # fmt: skip
        if "sleep" not in skip:
            rows = bench_fanout(url, settings, workers, args.children, args.sleep)
            report.append(table(
                f"Sleep stand-in (not ML work): a parent with {args.children} children "
                f"sleeping {args.sleep:g} s each",
                rows,
                [("workers", "workers", "d"), ("seconds", "seconds", ".2f"),
                 ("speed-up", "speedup", ".2f"), ("ideal", "ideal", ".2f")],
            ))  # fmt: skip
        if "wakeup" not in skip:
            rows = bench_wakeup_postgres(url, settings, args.wakeup_rounds, args.wakeup_jobs)
            rows += bench_wakeup_sqlite(settings, args.wakeup_rounds, args.wakeup_jobs)
            report.append(table(
                f"Wake-up: request -> result of a no-op job, 1 idle worker polling every "
                f"{settings.worker_poll_interval_s:g} s, {args.wakeup_rounds} interleaved rounds",
                rows,
                [("database", "database", "s"), ("mode", "mode", "s"), ("jobs", "jobs", "d"),
                 ("median ms", "median_ms", ".1f"), ("p95 ms", "p95_ms", ".1f"),
                 ("max ms", "max_ms", ".1f"), ("claim ms median", "claim_ms", ".1f")],
            ))  # fmt: skip
        if not {"chunked", "transfer"} <= skip:
            staged = stage_fragments(url, args.fragments, args.window)
            logger.info("staged %d fragments", staged["fragments"])
        if "chunked" not in skip:
            rows = bench_chunked(url, settings, workers)
            report.append(table(
                f"Chunked job: all-pairs SSD of {staged['fragments']} fragments "
                f"({staged['window']} frames) split into matching.ssd_rows children",
                rows,
                [("workers", "workers", "d"), ("chunks", "chunks", "d"),
                 ("seconds", "seconds", ".1f"), ("speed-up", "speedup", ".2f")],
            ))  # fmt: skip
        if "transfer" not in skip:
            if "chunked" in skip:
                bench_chunked(url, settings, [1])  # the model needs matched fragments
            rows = bench_transfer(url, settings, args.blends, args.transfers)
            report.append(table(
                "Transfer: request to result, 1 idle worker process (warm), interleaved",
                rows,
                [("run", "run", "d"), ("mode", "mode", "s"), ("input s", "input_s", ".1f"),
                 ("first (cold) s", "first_s", ".2f"),
                 ("request->result s", "request_to_result_s", ".2f"),
                 ("job run s", "job_run_s", ".2f"), ("claim ms", "claim_ms", ".0f"),
                 ("model prep s", "prepare_s", ".1f")],
            ))  # fmt: skip
    print("\n\n".join(report))  # noqa: T201 - the benchmark's output
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
