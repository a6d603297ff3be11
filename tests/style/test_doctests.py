import doctest
import importlib

import pytest

MODULES = ["features", "models", "evaluation", "inversion", "effort", "experts", "active",
           "artifacts", "dataset", "plots", "simulated", "blend_plan"]  # fmt: skip


@pytest.mark.parametrize("name", MODULES)
def test_doctests(name):
    module = importlib.import_module(f"app.style.{name}")
    result = doctest.testmod(module)
    assert result.failed == 0
