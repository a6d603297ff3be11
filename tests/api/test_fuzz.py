"""Schema-driven fuzzing: every operation of the app's own OpenAPI, bounded, never a 5xx.

Runs as an admin (so requests get past authentication) on both databases; each operation
gets ``FUZZ_EXAMPLES`` generated requests (derandomised, so a failure reproduces). Error
answers must have the ``{"code", "detail"}`` body.
"""

from __future__ import annotations

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings

FUZZ_EXAMPLES = 6
SKIP_OPERATIONS = {"POST /api/v1/auth/logout"}  # would only drop the fuzzing session


def _check(case, headers) -> None:
    response = case.call(headers=headers)
    where = f"{case.method} {case.formatted_path}"
    assert response.status_code < 500, f"{where} -> {response.status_code}: {response.text[:500]}"
    ctype = response.headers.get("content-type") or ""
    if isinstance(ctype, list):
        ctype = ctype[0] if ctype else ""
    if response.status_code >= 400 and ctype.startswith("application/json"):
        assert set(response.json()) == {"code", "detail"}, (where, response.text[:500])


@pytest.mark.slow
def test_no_server_errors(app, admin):
    schema = schemathesis.openapi.from_asgi("/api/v1/openapi.json", app)
    failures: list[str] = []
    n_operations = 0
    for result in schema.get_all_operations():
        operation = result.ok()
        label = f"{operation.method.upper()} {operation.path}"
        if label in SKIP_OPERATIONS:
            continue
        n_operations += 1

        @given(case=operation.as_strategy())
        @settings(
            max_examples=FUZZ_EXAMPLES,
            deadline=None,
            suppress_health_check=list(HealthCheck),
            derandomize=True,
            database=None,
        )
        def run(case) -> None:
            _check(case, admin.headers)

        try:
            run()
        except AssertionError as exc:
            failures.append(f"{label}: {str(exc).splitlines()[0][:400]}")
    assert n_operations > 20
    assert failures == []
