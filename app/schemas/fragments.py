"""Fragment schemas."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated

from pydantic import BaseModel, Field, model_validator

from app.schemas.common import EffortValues, ItemList, ORMModel

MAX_FRAME = 10**9
ActionName = Annotated[str, Field(min_length=1, max_length=128)]
ESTIMATE_DESCRIPTION = (
    "the machine Effort estimate (the item's label with source = estimate), null while it "
    "is missing; shown to admins always, to other users when the project shows estimates"
)


class FragmentCreate(BaseModel):
    """Frames ``[start, end)`` of the take, or ``whole: true`` for all of it."""

    action: ActionName
    start: Annotated[int, Field(ge=0, le=MAX_FRAME)] | None = None
    end: Annotated[int, Field(ge=1, le=MAX_FRAME)] | None = None
    whole: bool = False

    @model_validator(mode="after")
    def _range_or_whole(self) -> FragmentCreate:
        if self.whole:
            if self.start is not None or self.end is not None:
                raise ValueError("give either whole=true or start and end, not both")
        elif self.start is None or self.end is None:
            raise ValueError("start and end are required unless whole=true")
        elif self.end <= self.start:
            raise ValueError(f"end ({self.end}) must be greater than start ({self.start})")
        return self


class FragmentRead(ORMModel):
    id: int
    take_id: int
    start: int
    end: int
    n_frames: int
    action: str
    cluster: int | None
    created_at: datetime
    estimate: EffortValues | None = Field(None, description=ESTIMATE_DESCRIPTION)


class FragmentList(ItemList[FragmentRead]):
    pass
