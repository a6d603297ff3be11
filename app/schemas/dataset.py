"""Dataset export / import."""

from __future__ import annotations

from pydantic import BaseModel


class DatasetImportResult(BaseModel):
    """The ``result`` of a ``datasets.import`` job."""

    fragments: int
    blends: int
    labels: int
