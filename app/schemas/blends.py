"""Blend generation and generated blends."""

from __future__ import annotations

from datetime import datetime
from typing import Any, Literal

from pydantic import AliasChoices, BaseModel, ConfigDict, Field, model_validator

from app.schemas.common import EffortValues
from app.schemas.fragments import ESTIMATE_DESCRIPTION
from app.style.vocabulary import ALPHA_RANGE


class BlendGenerateRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    count: int = Field(20, ge=1, le=10_000, description="how many blends to generate")
    alpha_min: float = Field(
        ALPHA_RANGE[0], ge=ALPHA_RANGE[0], le=ALPHA_RANGE[1], allow_inf_nan=False
    )
    alpha_max: float = Field(
        ALPHA_RANGE[1], ge=ALPHA_RANGE[0], le=ALPHA_RANGE[1], allow_inf_nan=False
    )
    seed: int = Field(0, ge=0, le=2**31 - 1)
    fragment_i: int | None = Field(
        None, ge=1, le=2**31 - 1, description="with fragment_j: blend only this pair"
    )
    fragment_j: int | None = Field(None, ge=1, le=2**31 - 1)
    strategy: Literal["active", "random"] | None = Field(
        None,
        description="active: the blends the active model is least sure about (its posterior "
        "variance); random: uniform pairs and alphas. Default: active once a model is active",
    )

    @model_validator(mode="after")
    def _ordered(self) -> BlendGenerateRequest:
        if self.alpha_min > self.alpha_max:
            raise ValueError(
                f"alpha_min ({self.alpha_min}) must not exceed alpha_max ({self.alpha_max})"
            )
        if (self.fragment_i is None) != (self.fragment_j is None):
            raise ValueError("give both fragment_i and fragment_j, or neither")
        return self


class BlendRead(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    fragment_i: int = Field(validation_alias=AliasChoices("fragment_i", "fragment_i_id"))
    fragment_j: int = Field(validation_alias=AliasChoices("fragment_j", "fragment_j_id"))
    alpha: float
    n_frames: int
    method: str
    quality: dict[str, Any]
    flagged: bool
    created_at: datetime
    estimate: EffortValues | None = Field(None, description=ESTIMATE_DESCRIPTION)


class BlendList(BaseModel):
    items: list[BlendRead]
    total: int
