"""Trained style models and the Figure 1 curve."""

from __future__ import annotations

from datetime import datetime
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

ModelKind = Literal["krr", "svr", "ridge", "linear"]


class TrainRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    kind: ModelKind = Field("krr", description="regressor family")


class ModelRead(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    kind: str
    version: int
    hyperparameters: dict[str, Any]
    cv_scores: dict[str, Any]
    n_labels: int
    active: bool
    decision: dict[str, Any]
    created_at: datetime


class ModelList(BaseModel):
    items: list[ModelRead]
    total: int


class CurveRead(BaseModel):
    """Predicted Effort of the blend of two fragments as alpha varies (Figure 1)."""

    alpha: list[float]
    flow: list[float]
    weight: list[float]
    time: list[float]
