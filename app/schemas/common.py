"""Shared schema pieces: list envelopes, ids, errors and the Effort triple."""

from __future__ import annotations

from typing import Annotated, Generic, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field

from app.style.vocabulary import EFFORT_RANGE

T = TypeVar("T")

MAX_ID = 2**31 - 1
DbId = Annotated[int, Field(ge=1, le=MAX_ID)]
Effort = Annotated[float, Field(ge=EFFORT_RANGE[0], le=EFFORT_RANGE[1], allow_inf_nan=False)]
ItemType = Literal["fragment", "blend"]


class ORMModel(BaseModel):
    model_config = ConfigDict(from_attributes=True)


class ItemList(BaseModel, Generic[T]):
    """``{"items": [...], "total": N}``: one page of a list and the unpaged count."""

    items: list[T]
    total: int


class ErrorRead(BaseModel):
    code: str
    detail: str


class EffortValues(BaseModel):
    flow: Effort
    weight: Effort
    time: Effort


class ItemRef(BaseModel):
    item_type: ItemType
    item_id: DbId


ERROR_RESPONSES: dict[int | str, dict] = {
    401: {"model": ErrorRead, "description": "not authenticated"},
    403: {"model": ErrorRead, "description": "role not allowed"},
    404: {"model": ErrorRead, "description": "unknown id"},
    409: {"model": ErrorRead, "description": "conflict"},
    422: {"model": ErrorRead, "description": "invalid input"},
    503: {"model": ErrorRead, "description": "the database could not complete the request"},
}
