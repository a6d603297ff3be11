"""Project settings and anchor schemas."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

from app.schemas.common import DbId, ItemType, ORMModel
from app.style.vocabulary import FACTORS


class ProjectRead(ORMModel):
    show_estimates: bool
    show_anchors: bool
    labels_per_item: int
    repeat_share: float


class ProjectUpdate(BaseModel):
    """Partial update: omitted fields keep their value."""

    model_config = ConfigDict(extra="forbid")

    show_estimates: bool | None = None
    show_anchors: bool | None = None
    labels_per_item: Annotated[int, Field(ge=1, le=100)] | None = None
    repeat_share: Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)] | None = None


Factor = Literal[FACTORS]  # type: ignore[valid-type]
Pole = Literal["bound", "free", "strong", "light", "sudden", "sustained"]


class AnchorSet(BaseModel):
    factor: Factor
    pole: Pole
    item_type: ItemType
    item_id: DbId


class AnchorRead(BaseModel):
    factor: Factor
    pole: Pole
    item_type: ItemType
    item_id: int
    motion_url: str


class AnchorList(BaseModel):
    items: list[AnchorRead]
