"""Dataset export / import."""

from __future__ import annotations

from pydantic import BaseModel


class DatasetImportResult(BaseModel):
    fragments: int
    blends: int
    labels: int
