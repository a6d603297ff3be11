"""Style transfers."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import AliasChoices, BaseModel, ConfigDict, Field, model_validator

from app.schemas.jobs import JobRead

EFFORT_LOW = -3.0
EFFORT_HIGH = 3.0


class EffortTarget(BaseModel):
    model_config = ConfigDict(extra="forbid")

    flow: float = Field(ge=EFFORT_LOW, le=EFFORT_HIGH, allow_inf_nan=False)
    weight: float = Field(ge=EFFORT_LOW, le=EFFORT_HIGH, allow_inf_nan=False)
    time: float = Field(ge=EFFORT_LOW, le=EFFORT_HIGH, allow_inf_nan=False)


class EffortKeyframe(EffortTarget):
    time_s: float = Field(
        ge=0.0, le=86_400.0, allow_inf_nan=False, description="seconds from the take's start"
    )


class TransferCreate(BaseModel):
    """Exactly one of ``target`` (one style for the whole take) or ``keyframes``."""

    model_config = ConfigDict(extra="forbid")

    take_id: int = Field(ge=1, le=2**31 - 1)
    target: EffortTarget | None = None
    keyframes: list[EffortKeyframe] | None = Field(None, min_length=1, max_length=1000)

    @model_validator(mode="after")
    def _one_goal(self) -> TransferCreate:
        if (self.target is None) == (self.keyframes is None):
            raise ValueError("give exactly one of 'target' or 'keyframes'")
        if self.keyframes is not None:
            times = [k.time_s for k in self.keyframes]
            if any(b <= a for a, b in zip(times, times[1:], strict=False)):
                raise ValueError("keyframes must have strictly increasing time_s")
        return self


class TransferRead(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    take_id: int = Field(validation_alias=AliasChoices("take_id", "input_take_id"))
    status: str
    target: dict[str, float] | None
    keyframes: list[dict[str, float]] | None
    result_take_id: int | None
    job_id: int | None
    report: dict[str, Any] | None
    created_at: datetime


class TransferList(BaseModel):
    items: list[TransferRead]
    total: int


class TransferCreated(BaseModel):
    transfer: TransferRead
    job: JobRead
