"""The job worker: claims jobs from the database and runs their service functions.

Every statement on the ``jobs`` table (enqueue, claim, heartbeat, progress, completion,
failure, release, cancellation, parent settlement, lease sweep, pruning) lives in
:mod:`app.services.jobs`, behind one lease-ownership guard; the values passed around them
(the claimed job, its lease, the task's context protocol, the job logger) are in
:mod:`app.services.job_types`. This package decides when to call them and runs the tasks.

Modules
-------
loop
    :class:`worker.loop.Worker`: sweep, claim, run one job, record its outcome; idle waits;
    :func:`worker.loop.drain` for deterministic runs.
context
    :class:`worker.context.JobContext`, what a task receives (progress, cancellation,
    children); services see it as the protocol :class:`app.services.job_types.TaskContext`.
heartbeat
    the thread that extends the current job's lease and the worker's row.
wakeup
    how an idle worker waits: LISTEN/NOTIFY on PostgreSQL, an in-process event, or polling.
tasks
    task name -> ``"module:function"``, imported lazily.
retry
    :class:`worker.retry.RetryPolicy`.
scheduler
    one ``models.train`` per schedule period across all workers (database lock row), and
    pruning of old finished jobs.
pool
    ``motionstyle worker --concurrency N``: N processes, signal handling, one process's body.
inprocess
    the worker thread of ``motionstyle serve`` on the embedded SQLite.

Why our own jobs table rather than procrastinate
------------------------------------------------
procrastinate is well kept and does the PostgreSQL part well (its fetch-job function, stalled
job detection and retry objects are the model for ours), but it is PostgreSQL-only (PL/pgSQL
functions, LISTEN/NOTIFY) and the embedded default must run on SQLite with the same code. We
use LISTEN/NOTIFY too, but only to wake idle workers sooner: polling stays the fallback and
the only path between SQLite processes. procrastinate would also keep jobs in its own tables,
apart from the ``jobs`` rows the API returns and the services enqueue in their own
transactions. So the queue is our own code on SQLAlchemy Core over one ``jobs`` table: the
same claim, lease, sweep and retry shape, on both databases.
"""
