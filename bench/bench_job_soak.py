"""Job-table soak: do claims, the jobs page and the lease sweep stay flat under 1,000,000
finished jobs, and how fast does pruning remove them?

Two temporary PostgreSQL databases (``--admin-url``, dropped at the end), migrated alike:
*empty* holds no finished jobs, *soaked* ``--finished`` of them (generated in the database
by one ``INSERT ... SELECT generate_series``: succeeded, failed and cancelled, each with a
result or an error, a kind out of six, finished over the last 30 days, a tenth of them
children of another finished job), then ``VACUUM ANALYZE``. In rounds alternating between
the two (ABAB, ``--rounds``), each op is timed ``--n`` times:

- **claim**: enqueue one no-op job and commit, then :func:`app.services.jobs.claim_next`
  (the worker's claim: ``UPDATE ... WHERE id = (SELECT ... FOR UPDATE SKIP LOCKED)``),
  then complete it -- the claim alone is timed;
- **jobs page**: :func:`app.services.jobs.list_jobs`, newest first, 50 rows and the total
  (what ``GET /api/v1/jobs`` runs for an admin), and the same for one user's jobs;
- **sweep**: :func:`app.services.jobs.sweep_expired_leases` (every worker runs it).

Last, pruning on the soaked database: :func:`app.services.jobs.prune_finished_jobs` with the
scheduler's defaults, batch after batch, until everything older than the retention is gone:
rows deleted per second, and the claim timed again after it.

Run: ``.venv/bin/python -m bench.bench_job_soak [--finished 1000000] [--rounds 4]``.
It stops by itself; the insert and the prune take a few minutes on this machine.

Measured 2026-12-18 on the shared 2-core machine (load average 5-8 from other work), 4 rounds
x 30 of each op, medians / p95 in ms, empty -> 1,000,000 finished jobs:

    op                     before the count limit and ix_jobs_created_by   after (0013)
    claim                  4.5 / 12.1  ->  7.9 / 13.8                      11.8 / 28.4 -> 8.7 / 23.4
    jobs page (admin)      3.2 / 7.9   ->  65.4 / 77.7  (20.6x)            8.0 / 17.7 -> 10.0 / 19.6
    jobs page (one user)   2.3 / 6.5   ->  197.5 / 227.9 (87.7x)           6.3 / 20.1 -> 10.8 / 21.1
    sweep                  1.1 / 6.2   ->  1.4 / 5.8                       3.7 / 12.5 -> 4.9 / 14.3
    claim after pruning                    4.3 / 12.4                                     4.0 / 8.5
    prune                  1,000,125 jobs in 113 s (8,817/s)               in 169 s (5,928/s)

The claim's plan is an index scan of ``ix_jobs_claim`` on ``status = 'queued'`` (0.3 ms to
execute with a million finished rows); its median moves with the machine's load, not with
the finished jobs. The two runs were minutes apart under different load: compare within a
column (empty against soaked, interleaved), not across.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from datetime import timedelta
from pathlib import Path

import sqlalchemy as sa

REPO_ROOT = Path(__file__).resolve().parent.parent
if str(REPO_ROOT) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(REPO_ROOT))

from app.db import build_engine, build_session_factory  # noqa: E402
from app.services import jobs  # noqa: E402
from app.tables.base import utcnow  # noqa: E402
from bench.bench_queue import temporary_database  # noqa: E402
from bench.common import print_table  # noqa: E402

DEFAULT_ADMIN_URL = "postgresql+psycopg://postgres@127.0.0.1:5432/test"
KINDS = ("transfers.run", "training.train", "blends.generate", "matching.run",
         "matching.ssd_rows", "evaluations.run")

FILL_SQL = """
INSERT INTO jobs (kind, payload, status, priority, progress, message, attempts,
                  max_attempts, scheduled_at, started_at, finished_at, cancel_requested,
                  error_type, error, result, parent_id, created_by_id, created_at, updated_at)
SELECT (ARRAY{kinds})[1 + g % 6],
       json_build_object('n', g),
       CASE WHEN g % 20 = 0 THEN 'failed' WHEN g % 50 = 1 THEN 'cancelled'
            ELSE 'succeeded' END,
       0, 1.0, '', 1, 3,
       t - interval '2 seconds', t - interval '1 second', t, false,
       CASE WHEN g % 20 = 0 THEN 'RuntimeError' END,
       CASE WHEN g % 20 = 0 THEN 'failed in the soak' END,
       CASE WHEN g % 20 = 0 THEN NULL ELSE json_build_object('ok', true, 'n', g) END,
       NULL, 1 + g % 50, t, t
FROM (SELECT g, now() - (g * interval '30 days' / :n) AS t
      FROM generate_series(1, :n) AS g) AS s
"""

# a tenth of the finished jobs become children of the one just before them
PARENT_SQL = "UPDATE jobs SET parent_id = id - 1 WHERE id % 10 = 0 AND status <> 'queued'"


def _fill(url: str, n: int) -> float:
    engine = build_engine(url)
    t0 = time.perf_counter()
    kinds = "[" + ", ".join(f"'{k}'" for k in KINDS) + "]"
    with engine.begin() as conn:
        conn.exec_driver_sql("SET LOCAL synchronous_commit = off")
        conn.execute(sa.text(FILL_SQL.format(kinds=kinds)), {"n": n})
        conn.execute(sa.text(PARENT_SQL))
    with engine.connect().execution_options(isolation_level="AUTOCOMMIT") as conn:
        conn.exec_driver_sql("VACUUM ANALYZE jobs")
    engine.dispose()
    return time.perf_counter() - t0


def _time_ms(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return (time.perf_counter() - t0) * 1000.0


def _claim_once(factory) -> float:
    with factory() as session:
        jobs.enqueue_job(session, "jobs.noop", {"echo": 0})
        session.commit()
    with factory() as session:
        claimed = None

        def claim() -> None:
            nonlocal claimed
            claimed = jobs.claim_next(session, "soak-worker", 60.0)

        ms = _time_ms(claim)
        if claimed is None:
            raise RuntimeError("the queued job was not claimed")
        jobs.complete_job(session, claimed, {"echo": 0})
    return ms


def _page_once(factory, created_by_id: int | None) -> float:
    with factory() as session:
        return _time_ms(lambda: jobs.list_jobs(session, created_by_id=created_by_id, limit=50))


def _sweep_once(factory) -> float:
    return _time_ms(lambda: jobs.sweep_expired_leases(factory))


OPS = {
    "claim": _claim_once,
    "jobs page (admin)": lambda f: _page_once(f, None),
    "jobs page (one user)": lambda f: _page_once(f, 7),
    "sweep": _sweep_once,
}


def _measure(factory, n: int) -> dict[str, list[float]]:
    out: dict[str, list[float]] = {op: [] for op in OPS}
    for _ in range(n):
        for op, fn in OPS.items():
            out[op].append(fn(factory))
    return out


def _prune(factory, batch_size: int) -> tuple[int, float, int]:
    older_than = utcnow() + timedelta(days=1)  # everything finished counts as old
    deleted, batches = 0, 0
    t0 = time.perf_counter()
    while True:
        got = jobs.prune_finished_jobs(factory, older_than=older_than, batch_size=batch_size,
                                       max_batches=1)
        batches += 1
        if got == 0:
            break
        deleted += got
        if batches % 100 == 0:
            rate = deleted / (time.perf_counter() - t0)
            print(f"  pruned {deleted:,} ({rate:,.0f}/s)", flush=True)
    return deleted, time.perf_counter() - t0, batches


def _pct(samples: list[float], q: float) -> float:
    return statistics.quantiles(samples, n=100)[q - 1] if len(samples) >= 2 else samples[0]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench.bench_job_soak",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--finished", type=int, default=1_000_000)
    parser.add_argument("--rounds", type=int, default=4)
    parser.add_argument("--n", type=int, default=50, help="timings of each op per round")
    parser.add_argument("--batch-size", type=int, default=1000, help="prune batch size")
    parser.add_argument("--no-prune", action="store_true")
    parser.add_argument("--admin-url", default=DEFAULT_ADMIN_URL)
    args = parser.parse_args(argv)

    with temporary_database(args.admin_url) as empty_url, \
            temporary_database(args.admin_url) as soaked_url:
        print(f"filling: {args.finished:,} finished jobs ...", flush=True)
        fill_s = _fill(soaked_url, args.finished)
        print(f"  {fill_s:.0f} s", flush=True)
        engines = {"empty": build_engine(empty_url), "soaked": build_engine(soaked_url)}
        factories = {k: build_session_factory(e) for k, e in engines.items()}
        samples = {k: {op: [] for op in OPS} for k in factories}
        for name in factories:  # untimed warm-up: connections, prepared statements
            _measure(factories[name], 5)
        for r in range(args.rounds):
            order = ("empty", "soaked") if r % 2 == 0 else ("soaked", "empty")
            for name in order:
                for op, values in _measure(factories[name], args.n).items():
                    samples[name][op].extend(values)
            print(f"  round {r + 1}/{args.rounds}", flush=True)
        rows = []
        for op in OPS:
            e, s = samples["empty"][op], samples["soaked"][op]
            rows.append([op, f"{statistics.median(e):.2f}", f"{_pct(e, 95):.2f}",
                         f"{statistics.median(s):.2f}", f"{_pct(s, 95):.2f}",
                         f"{statistics.median(s) / statistics.median(e):.2f}x"])
        pruned = None
        if not args.no_prune:
            print("pruning the soaked database ...", flush=True)
            pruned = _prune(factories["soaked"], args.batch_size)
            after = [_claim_once(factories["soaked"]) for _ in range(args.n)]
            rows.append(["claim after pruning", "", "", f"{statistics.median(after):.2f}",
                         f"{_pct(after, 95):.2f}", ""])
        for e in engines.values():
            e.dispose()
    print_table(
        ["op", "empty median ms", "p95", f"{args.finished:,} finished median ms", "p95",
         "soaked / empty"],
        rows,
        title=f"PostgreSQL, {args.rounds} alternating rounds x {args.n} of each op",
    )
    print(f"fill: {args.finished:,} rows in {fill_s:.0f} s")
    if pruned is not None:
        deleted, secs, batches = pruned
        print(f"prune: {deleted:,} jobs in {secs:.0f} s ({deleted / secs:,.0f}/s), "
              f"{batches} batches of up to {args.batch_size}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
