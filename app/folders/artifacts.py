"""Model artefact files: :func:`app.style.artifacts.save_artifact` bytes on disk."""

from __future__ import annotations

from pathlib import Path

from app.style.artifacts import ArtifactError, StyleModelArtifact, load_artifact, save_artifact

__all__ = ["save_artifact_path", "load_artifact_path"]


def save_artifact_path(obj: StyleModelArtifact, path) -> Path:
    """Write :func:`app.style.artifacts.save_artifact` bytes to ``path``."""
    p = Path(path)
    p.write_bytes(save_artifact(obj))
    return p


def load_artifact_path(path) -> StyleModelArtifact:
    """Read an artefact file; the error names the file."""
    p = Path(path)
    try:
        return load_artifact(p.read_bytes())
    except ArtifactError as exc:
        raise ArtifactError(f"{p}: {exc}") from None
