"""Shared test policy.

PostgreSQL and Chromium tests skip on a laptop that lacks them (saying so), but under
``CI=true`` a missing PostgreSQL or Chromium is a failure, never a skip.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

pytest_plugins = ["tests.dbfixtures"]

REPO_ROOT = Path(__file__).resolve().parent.parent
SHARED_DATA = REPO_ROOT.parent / "shared" / "data" / "bandai-namco-1"
CHROMIUM = Path("/usr/bin/chromium")
DEFAULT_TEST_POSTGRES_URL = "postgresql+psycopg://postgres@127.0.0.1:5432/test"


def in_ci() -> bool:
    return os.environ.get("CI", "").lower() in {"1", "true", "yes"}


def missing(what: str) -> None:
    """Skip locally, fail in CI."""
    if in_ci():
        pytest.fail(f"{what} is required under CI=true but is not available", pytrace=False)
    pytest.skip(f"{what} not available on this machine")


def postgres_url() -> str:
    return os.environ.get("MOTIONSTYLE_TEST_POSTGRES_URL", DEFAULT_TEST_POSTGRES_URL)


@pytest.fixture(scope="session")
def postgres_admin_url() -> str:
    """URL of a reachable PostgreSQL server (tests create their own databases on it)."""
    import sqlalchemy as sa

    url = postgres_url()
    engine = sa.create_engine(url)
    try:
        with engine.connect() as conn:
            conn.execute(sa.text("select 1"))
    except Exception as exc:  # noqa: BLE001 - any connection failure means "not available"
        missing(f"PostgreSQL at {url} ({type(exc).__name__})")
    finally:
        engine.dispose()
    return url


@pytest.fixture(scope="session")
def chromium_path() -> Path:
    if not CHROMIUM.exists():
        missing(f"Chromium at {CHROMIUM}")
    return CHROMIUM


@pytest.fixture(scope="session")
def blender_path() -> Path:
    """Debian's Blender (``apt-get install blender``; `.ci/run` installs it)."""
    import shutil

    found = shutil.which("blender")
    if not found:
        missing("Blender (the blender command)")
    return Path(found)


@pytest.fixture(scope="session")
def bandai_dir() -> Path:
    data = SHARED_DATA / "data"
    if not data.is_dir():
        missing(f"the Bandai Namco corpus at {data}")
    return data
