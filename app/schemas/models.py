"""Trained style models and the Figure 1 curve."""

from __future__ import annotations

from datetime import datetime
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from app.style.vocabulary import MODEL_KINDS

ModelKind = Literal[MODEL_KINDS]  # type: ignore[valid-type]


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


class CurveBand(BaseModel):
    """One factor's band: posterior sd and mean -+ width_sd * sd, per alpha."""

    sd: list[float]
    lower: list[float]
    upper: list[float]


class CurveUncertainty(BaseModel):
    """Where the model is unsure along the curve (kernel ridge's GP posterior)."""

    method: Literal["gp_posterior"]
    width_sd: float = Field(description="half-width of the band in standard deviations")
    flow: CurveBand
    weight: CurveBand
    time: CurveBand


class CurveRead(BaseModel):
    """Predicted Effort of the blend of two fragments as alpha varies (Figure 1)."""

    alpha: list[float]
    flow: list[float]
    weight: list[float]
    time: list[float]
    uncertainty: CurveUncertainty | None = Field(
        description="per-factor uncertainty band; null for models without a predictive "
        "variance (all but krr)"
    )
    uncertainty_note: str = Field(description="what the band is, or why there is none")
