"""One vocabulary: the Effort factors, the Effort and alpha intervals and the regressor kinds
are defined once (app/style/vocabulary.py, and frontend/effort.js for the browser), and job
idempotency keys are built by the jobs module only."""

from __future__ import annotations

import ast
import json
import re
from pathlib import Path

import pytest

from app.services import jobs
from app.style import vocabulary

REPO = Path(__file__).resolve().parent.parent
OWNER = "app/style/vocabulary.py"
#: Names that, bound at module level anywhere else, would be a second definition.
NAMES = {
    "FACTORS", "MODEL_KINDS", "MODEL_CHOICES", "EFFORT_RANGE", "ALPHA_RANGE",
    "EFFORT_MIN", "EFFORT_MAX", "EFFORT_LOW", "EFFORT_HIGH", "EFFORT_LIMIT",
    "ALPHA_MIN", "ALPHA_MAX", "ALPHA_LOW", "ALPHA_HIGH",
}  # fmt: skip
#: Modules that still hold their own copy, and why. Remove an entry when its module imports
#: the vocabulary; the test fails when an entry is no longer needed.
PENDING: dict[str, str] = {}


def _python_files() -> list[Path]:
    return sorted(p for d in ("app", "worker") for p in (REPO / d).rglob("*.py"))


def second_definitions(source: str, filename: str) -> list[str]:
    """Module-level bindings in ``source`` of a vocabulary name or of a copy of its value."""
    values = {vocabulary.FACTORS, vocabulary.MODEL_KINDS}
    found = []
    for node in ast.parse(source, filename).body:
        if not isinstance(node, ast.Assign | ast.AnnAssign):
            continue
        targets = node.targets if isinstance(node, ast.Assign) else [node.target]
        names = [n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name)]
        try:
            value = ast.literal_eval(node.value) if node.value is not None else None
        except ValueError:
            value = None
        if isinstance(value, list):
            value = tuple(value)
        if set(names) & NAMES or (isinstance(value, tuple) and value in values):
            found.append(f"{filename}:{node.lineno}: {', '.join(names)}")
    return found


def test_only_the_vocabulary_module_defines_the_vocabulary():
    found = {}
    for path in _python_files():
        rel = str(path.relative_to(REPO))
        if rel != OWNER:
            hits = second_definitions(path.read_text(), rel)
            if hits:
                found[rel] = hits
    unexpected = [h for rel, hits in found.items() if rel not in PENDING for h in hits]
    assert unexpected == [], "defined outside " + OWNER + ":\n" + "\n".join(unexpected)
    stale = sorted(set(PENDING) - set(found))
    assert stale == [], f"no longer defines its own copy, drop it from PENDING: {stale}"


@pytest.mark.parametrize(
    "source",
    [
        'FACTORS = ("flow", "weight", "time")\n',
        "EFFORT_LOW = -3.0\n",
        'KINDS: tuple[str, ...] = ("linear", "ridge", "krr", "svr")\n',
        'ORDER = ["flow", "weight", "time"]\n',
    ],
)
def test_the_check_finds_a_copy(source):
    assert second_definitions(source, "m.py")


def test_the_check_lets_imports_and_other_tuples_pass():
    source = 'from app.style.vocabulary import FACTORS\nPOLES = ("bound", "free")\n'
    assert second_definitions(source, "m.py") == []


def _js_constants(text: str) -> dict[str, list]:
    pattern = re.compile(r"^export const (\w+) = (\[[^\]]*\]);", re.M)
    return {name: json.loads(body) for name, body in pattern.findall(text)}


def test_the_front_end_uses_the_same_values():
    js = _js_constants((REPO / "frontend" / "effort.js").read_text())
    assert js["FACTOR_KEYS"] == list(vocabulary.FACTORS)
    assert js["EFFORT_RANGE"] == list(vocabulary.EFFORT_RANGE)
    assert js["ALPHA_RANGE"] == list(vocabulary.ALPHA_RANGE)
    assert js["MODEL_KINDS"] == list(vocabulary.MODEL_KINDS)


def test_no_other_front_end_module_lists_the_factors():
    copy = re.compile(r'\[\s*"flow",\s*"weight",\s*"time"\s*\]')
    files = sorted((REPO / "frontend").glob("**/*.js"))
    hits = [
        str(p.relative_to(REPO)) for p in files
        if "vendor" not in p.parts and "node_modules" not in p.parts
        and p.name != "effort.js" and copy.search(p.read_text())
    ]  # fmt: skip
    assert hits == []


def test_idempotency_keys_are_built_by_the_jobs_module_only():
    assert jobs.scoped_key("transfers.run", 7, "abc") == "transfers.run:7:abc"
    assert jobs.scoped_key("transfers.run", 7, None) is None
    defs = [
        str(p.relative_to(REPO)) for p in _python_files()
        for node in ast.walk(ast.parse(p.read_text()))
        if isinstance(node, ast.FunctionDef) and node.name == "scoped_key"
    ]  # fmt: skip
    assert defs == ["app/services/jobs.py"]
