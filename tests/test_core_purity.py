"""The core (app.motion, app.style) must not pull in web or database libraries."""

import pkgutil
import subprocess
import sys

import app.motion
import app.style

FORBIDDEN = ("fastapi", "sqlalchemy", "pydantic", "starlette", "worker")


def _core_modules() -> list[str]:
    names = []
    for pkg in (app.motion, app.style):
        names.append(pkg.__name__)
        for info in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
            names.append(info.name)
    return names


def test_core_imports_no_web_or_db_code():
    modules = _core_modules()
    code = (
        "import importlib, sys\n"
        f"for m in {modules!r}: importlib.import_module(m)\n"
        f"bad = [m for m in sys.modules if m.split('.')[0] in {FORBIDDEN!r}]\n"
        "print(','.join(sorted(bad)))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"core imported: {out.stdout.strip()}"
