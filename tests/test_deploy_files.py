"""docker-compose.yml must be a valid deployment description (no Docker engine runs here)."""

import json
import shutil
import subprocess

import pytest
import yaml

from tests.conftest import REPO_ROOT

COMPOSE = REPO_ROOT / "docker-compose.yml"


def _has_compose_plugin() -> bool:
    if not shutil.which("docker"):
        return False
    out = subprocess.run(["docker", "compose", "version"], capture_output=True, text=True)
    return out.returncode == 0


def test_compose_structure():
    doc = yaml.safe_load(COMPOSE.read_text())
    services = doc["services"]
    assert set(services) == {"db", "api", "worker"}
    for name in ("api", "worker"):
        svc = services[name]
        assert svc["build"] == "."
        assert "MOTIONSTYLE_DATABASE_URL" in svc["environment"]
        assert svc["depends_on"]["db"]["condition"] == "service_healthy"
        assert "healthcheck" in svc
    assert services["worker"]["deploy"]["replicas"] == 2
    assert "healthcheck" in services["db"]
    assert (REPO_ROOT / "Dockerfile").is_file()


@pytest.mark.skipif(not _has_compose_plugin(), reason="docker compose plugin not installed")
def test_compose_config_valid():
    out = subprocess.run(
        ["docker", "compose", "-f", str(COMPOSE), "config", "--format", "json"],
        capture_output=True, text=True,
    )
    assert out.returncode == 0, out.stderr
    resolved = json.loads(out.stdout)["services"]
    assert set(resolved) == {"db", "api", "worker"}
    for name in ("api", "worker"):
        assert resolved[name]["environment"]["MOTIONSTYLE_DATABASE_URL"]
