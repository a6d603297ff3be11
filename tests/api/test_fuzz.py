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
# Rotating or revoking a token may end the caller's own: these run last, so they cannot
# turn every later operation into a 401 that the schema documents (the run would pass
# without having tested anything).
RUN_LAST = {
    "POST /api/v1/users/{user_id}/tokens/{token_id}/rotate",
    "POST /api/v1/users/{user_id}/tokens/{token_id}/revoke",
}
# operations that answer 401 to a valid caller by design (a login with a made-up code)
MAY_ONLY_REFUSE = {"POST /api/v1/auth/login"}
CHECKS = (not_a_server_error, status_code_conformance, response_schema_conformance)


def _check(case, headers, statuses: list[int]) -> None:
    response = case.call(headers=headers)
    statuses.append(response.status_code)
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


def _fuzz(operation, headers, statuses: list[int]) -> None:
    """``FUZZ_EXAMPLES`` generated requests of one operation, each answer checked."""

    @given(case=operation.as_strategy())
    @settings(
        max_examples=FUZZ_EXAMPLES,
        deadline=None,
        suppress_health_check=list(HealthCheck),
        derandomize=True,
        database=None,
    )
    def run(case) -> None:
        _check(case, headers, statuses)

    run()


@pytest.mark.slow
@pytest.mark.parametrize("role", ["admin", "expert", "client_user"])
def test_no_server_errors_and_answers_match_the_schema(app, request, role):
    user = request.getfixturevalue(role)
    schema = schemathesis.openapi.from_asgi("/api/v1/openapi.json", app)
    failures: list[str] = []
    statuses: dict[str, list[int]] = {}
    operations = [result.ok() for result in schema.get_all_operations()]
    operations.sort(key=lambda op: f"{op.method.upper()} {op.path}" in RUN_LAST)  # stable
    for operation in operations:
        label = f"{operation.method.upper()} {operation.path}"
        if label in SKIP_OPERATIONS:
            continue
        try:
            _fuzz(operation, user.headers, statuses.setdefault(label, []))
        except AssertionError as exc:
            failures.append(f"{label}: {str(exc).splitlines()[0][:400]}")
    assert len(statuses) > 20
    assert failures == []
    # the caller stayed signed in: every operation met at least one authenticated answer
    unauthenticated = sorted(
        label for label, codes in statuses.items()
        if set(codes) == {401} and label not in MAY_ONLY_REFUSE | RUN_LAST
    )
    assert unauthenticated == [], unauthenticated
