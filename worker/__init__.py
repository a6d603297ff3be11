"""The job worker: claims jobs from the database and runs their service functions.

Modules
-------
loop
    claim (``FOR UPDATE SKIP LOCKED`` on PostgreSQL, a single-statement claim on SQLite),
    lease + heartbeat, run, completion in one transaction, lease sweep, retries, cancellation,
    parent/children bookkeeping, :func:`worker.loop.drain` for deterministic runs.
tasks
    task name -> ``"module:function"``, imported lazily.
retry
    :class:`worker.retry.RetryPolicy`.
scheduler
    one ``models.train`` per schedule period across all workers (database lock row).
pool
    ``motionstyle worker --concurrency N``: N processes.
inprocess
    the worker thread of ``motionstyle serve`` on the embedded SQLite.

Why our own jobs table rather than procrastinate
------------------------------------------------
procrastinate is well kept and does the PostgreSQL part well (its fetch-job function, stalled
job detection and retry objects are the model for ours), but it is PostgreSQL-only (LISTEN/
NOTIFY, PL/pgSQL functions) and the embedded default must run on SQLite with the same code.
It would also keep jobs in its own tables, apart from the ``jobs`` rows the API returns and
the services enqueue in their own transactions. So the queue is our own code on SQLAlchemy Core
over one ``jobs`` table: the same claim, lease, sweep and retry shape, on both databases.
"""
