"""Run the examples in the style core's docstrings. Every module with an example is run
(found from the sources, so a new one is not forgotten), and a run that finds no example
fails instead of passing."""

import doctest
import importlib
import importlib.util
import pkgutil
import re
import types
from pathlib import Path

import pytest

import app.style

EXAMPLE = re.compile(r"^\s*>>> ", re.M)


def _modules_with_examples() -> list[str]:
    names = []
    for info in pkgutil.walk_packages(app.style.__path__, "app.style."):
        spec = importlib.util.find_spec(info.name)
        if spec.origin and EXAMPLE.search(Path(spec.origin).read_text()):
            names.append(info.name)
    return sorted(names)


MODULES = _modules_with_examples()


def check_doctests(module: types.ModuleType) -> None:
    result = doctest.testmod(module)
    assert result.attempted > 0, f"{module.__name__}: no doctest examples ran"
    assert result.failed == 0, f"{module.__name__}: {result.failed} examples failed"


@pytest.mark.parametrize("name", MODULES)
def test_doctests(name):
    check_doctests(importlib.import_module(name))


def test_the_modules_known_to_have_examples_are_run():
    known = {
        "features", "model_design", "evaluation", "experts", "blend_plan", "headroom", "vocabulary",
    }  # fmt: skip
    assert {f"app.style.{n}" for n in known} <= set(MODULES)


def test_a_module_without_examples_fails():
    module = types.ModuleType("no_examples", "A docstring without examples.")
    with pytest.raises(AssertionError, match="no doctest examples"):
        check_doctests(module)
