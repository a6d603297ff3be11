"""The application imports its route modules plainly: a route module that fails to import
stops the service instead of silently dropping its endpoints."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import app.api.routes
from app.main import API_ROUTES, ROUTE_MODULES

ROUTES_DIR = Path(app.api.routes.__file__).parent


def test_every_route_module_is_served():
    present = {p.stem for p in ROUTES_DIR.glob("*.py")} - {"__init__", "health"}
    assert sorted(ROUTE_MODULES) == sorted(present)
    assert all(hasattr(m, "router") for m in API_ROUTES)


def test_a_route_module_that_fails_to_import_stops_the_app():
    code = (
        "import sys\n"
        "sys.modules['app.api.routes.matching'] = None  # any import of it now fails\n"
        "from app.main import create_app\n"
        "from app.settings import Settings\n"
        "create_app(Settings(database_url='sqlite://'))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode != 0
    assert "import of app.api.routes.matching halted" in out.stderr, out.stderr[-2000:]
