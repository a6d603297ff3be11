"""Schema-driven fuzzing: every operation of the app's own OpenAPI, bounded, as each role.

Runs as an admin, an expert and a client on both databases; each operation gets
``FUZZ_EXAMPLES`` generated requests (derandomised, so a failure reproduces). Every answer is
checked by schemathesis: no 5xx, the status code is one the operation documents, and the body
matches the documented response schema; error answers have the ``{"code", "detail"}`` body.
"""

from __future__ import annotations

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    response_schema_conformance,
    status_code_conformance,
)

FUZZ_EXAMPLES = 5  # per operation and role: both databases x 3 roles in about 2 min
SKIP_OPERATIONS = {"POST /api/v1/auth/logout"}  # would only drop the fuzzing session
CHECKS = (not_a_server_error, status_code_conformance, response_schema_conformance)


def _check(case, headers) -> None:
    response = case.call(headers=headers)
    where = f"{case.method} {case.formatted_path}"
    assert response.status_code < 500, f"{where} -> {response.status_code}: {response.text[:500]}"
    ctype = response.headers.get("content-type") or ""
    if isinstance(ctype, list):
        ctype = ctype[0] if ctype else ""
    if response.status_code >= 400 and ctype.startswith("application/json"):
        assert set(response.json()) == {"code", "detail"}, (where, response.text[:500])
    try:
        case.validate_response(response, checks=CHECKS)
    except Exception as exc:  # noqa: BLE001 - schemathesis reports violations as its own types
        message = f"{where} -> {response.status_code}: {exc}".replace("\n", " ")
        raise AssertionError(message) from exc


@pytest.mark.slow
@pytest.mark.parametrize("role", ["admin", "expert", "client_user"])
def test_no_server_errors_and_answers_match_the_schema(app, request, role):
    user = request.getfixturevalue(role)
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
            _check(case, user.headers)

        try:
            run()
        except AssertionError as exc:
            failures.append(f"{label}: {str(exc).splitlines()[0][:400]}")
    assert n_operations > 20
    assert failures == []
