"""The one authorisation rule of ``app.access``, kept by tests rather than by comments.

Services take the caller (the signed-in ``User``) and decide with the owner check of
``app.access``; none takes a role flag such as ``is_admin``, and none lets a missing caller
mean "no check" by default (an unchecked read is a function of its own, e.g. ``get_take``
beside ``get_readable_take``).
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import re
from pathlib import Path

import app.services

APP = Path(__file__).resolve().parents[1] / "app"
ROLE_FLAGS = {"is_admin", "admin", "as_admin", "is_superuser"}


def _service_functions():
    modules = [importlib.import_module("app.access")] + [
        importlib.import_module(f"app.services.{m.name}")
        for m in pkgutil.iter_modules(app.services.__path__)
    ]
    for module in modules:
        for name, fn in inspect.getmembers(module, inspect.isfunction):
            if fn.__module__ == module.__name__:
                yield f"{module.__name__}.{name}", inspect.signature(fn)


def test_the_service_functions_are_found():
    names = {name for name, _ in _service_functions()}
    assert {"app.services.transfers.get_transfer", "app.services.jobs.get_job_for_user",
            "app.access.owns", "app.access.require"} <= names


def test_no_service_function_takes_a_role_flag_or_defaults_to_admin():
    wrong = []
    for name, sig in _service_functions():
        for p in sig.parameters.values():
            if p.name in ROLE_FLAGS:
                wrong.append(f"{name}({p.name}=...): pass the caller (user), not a role flag")
            if p.default is True and re.search(r"admin", p.name):
                wrong.append(f"{name}({p.name}=True)")
            mentions_user = re.search(r"\bUser\b", str(p.annotation)) or p.name == "user"
            if mentions_user and p.default is not inspect.Parameter.empty:
                wrong.append(f"{name}({p.name}={p.default!r}): the caller has no default")
    assert wrong == []


def test_no_code_in_app_passes_a_role_flag():
    """Routes pass ``user``, never ``is_admin=user.role == "admin"``."""
    hits = [
        f"{path.relative_to(APP)}:{n}"
        for path in sorted(APP.rglob("*.py"))
        if path.name != "access.py"
        for n, line in enumerate(path.read_text().splitlines(), 1)
        if re.search(r"\bis_admin\b", line)
    ]
    assert hits == []


# app/services/labels.py (the labelling queue, being reworked) still compares roles itself in
# _owned and list_labels; it moves to app.access.owns / require with that change
ROLE_CHECKS_PENDING: set[str] = set()


def test_role_and_owner_decisions_live_in_app_access():
    """Services and routes ask ``app.access`` (and routes' role dependencies in
    ``app/api/deps.py``); none compares the caller's role itself."""
    hits = [
        f"{path.relative_to(APP)}:{n}: {line.strip()}"
        for folder in ("services", "api/routes")
        for path in sorted((APP / folder).rglob("*.py"))
        if str(path.relative_to(APP)) not in ROLE_CHECKS_PENDING
        for n, line in enumerate(path.read_text().splitlines(), 1)
        if re.search(r"\buser\.role\b", line)
    ]
    assert hits == []
