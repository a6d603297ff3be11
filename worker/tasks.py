"""Task registry: job ``kind`` -> function ``fn(ctx: TaskContext, payload) -> dict``.

``payload`` is the task's model from :data:`app.schemas.tasks.TASK_PAYLOADS`, validated when the
job was enqueued and again when it is claimed; a task without a model receives its payload as
a dict.

Targets are ``"module:function"`` strings imported on first use, so a missing optional module
fails only the jobs that need it (with :class:`UnknownTask`, not retried) instead of the worker.
Strings also cross process boundaries, which is how tests and benchmarks hand extra tasks to
worker processes::

    registry = TaskRegistry({"test.sleep": "tests.worker.sample_tasks:sleep_and_mark"})

Tasks hold no business logic: each calls one service function, which calls the core.
"""

from __future__ import annotations

import importlib
import threading
from collections.abc import Callable, Mapping
from typing import Any, Union

from app.errors import InvalidInput

TaskFunction = Callable[[Any, dict], Any]
TaskTarget = Union[str, TaskFunction]  # noqa: UP007 - used at runtime in isinstance-free code

#: The service functions the worker runs, by task name.
BUILTIN_TASKS: dict[str, str] = {
    "matching.run": "app.services.matching:run_matching",
    "matching.ssd_rows": "app.services.matching:run_ssd_rows",
    "blends.generate_chunk": "app.services.blends:generate_blends_chunk",
    "evaluations.run_splits": "app.services.evaluations:run_evaluation_splits",
    "demo.prepare": "app.services.demo:prepare_demo",
    "blends.generate": "app.services.blends:generate_blends",
    "estimates.recompute": "app.services.estimates:recompute_estimates",
    "models.train": "app.services.training:train_model",
    "evaluations.run": "app.services.evaluations:run_evaluation",
    "transfers.run": "app.services.transfers:run_transfer",
    "datasets.export": "app.services.datasets:run_export",
    "datasets.import": "app.services.datasets:run_import",
    "library.import": "app.services.library:run_library_import",
    "jobs.noop": "worker.tasks:noop",
}


class UnknownTask(InvalidInput):
    """No function is registered (or importable) for a job's kind."""

    code = "unknown_task"


def noop(ctx: Any, payload: Any) -> dict:
    """Do nothing and succeed (queue benchmarks, smoke tests)."""
    return {"echo": payload.echo}


class TaskRegistry:
    """Map task names to functions, importing ``"module:function"`` targets lazily.

    Parameters
    ----------
    extra : mapping of name -> target, optional
        Added to (and overriding) the built-in tasks.
    include_builtin : bool
        Start from :data:`BUILTIN_TASKS`.
    """

    def __init__(
        self, extra: Mapping[str, TaskTarget] | None = None, *, include_builtin: bool = True
    ) -> None:
        self._targets: dict[str, TaskTarget] = dict(BUILTIN_TASKS) if include_builtin else {}
        self._resolved: dict[str, TaskFunction] = {}
        self._lock = threading.Lock()
        for name, target in (extra or {}).items():
            self.register(name, target)

    def register(self, name: str, target: TaskTarget) -> None:
        """Register ``target`` (a callable or ``"module:function"``) under ``name``."""
        if not name:
            raise InvalidInput("task name must not be empty")
        if isinstance(target, str) and ":" not in target:
            raise InvalidInput(f"task target must look like 'module:function', got {target!r}")
        with self._lock:
            self._targets[name] = target
            self._resolved.pop(name, None)

    def names(self) -> list[str]:
        return sorted(self._targets)

    def resolve(self, name: str) -> TaskFunction:
        """The function for task ``name``; raises :class:`UnknownTask` with the reason."""
        with self._lock:
            if name in self._resolved:
                return self._resolved[name]
            target = self._targets.get(name)
        if target is None:
            raise UnknownTask(f"unknown task {name!r}; registered tasks: {', '.join(self.names())}")
        if callable(target):
            fn = target
        else:
            module_name, _, attr = target.partition(":")
            try:
                module = importlib.import_module(module_name)
            except ImportError as exc:
                raise UnknownTask(
                    f"unknown task {name!r}: cannot import {module_name} ({exc})"
                ) from exc
            fn = getattr(module, attr, None)
            if fn is None or not callable(fn):
                raise UnknownTask(f"unknown task {name!r}: {module_name} has no function {attr}")
        with self._lock:
            self._resolved[name] = fn
        return fn
