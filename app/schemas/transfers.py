"""Style transfers."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import AliasChoices, BaseModel, ConfigDict, Field, model_validator

from app.schemas.common import Effort
from app.schemas.jobs import JobRead
from app.schemas.takes import MotionView


class EffortTarget(BaseModel):
    model_config = ConfigDict(extra="forbid")

    flow: Effort
    weight: Effort
    time: Effort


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
    clip_to_reach: bool = Field(
        False,
        description="clamp each snippet's target, factor by factor, into the range its "
        "candidate blends reach before choosing the blend (see the report's reachable_min "
        "and reachable_max)",
    )

    @model_validator(mode="after")
    def _one_goal(self) -> TransferCreate:
        if (self.target is None) == (self.keyframes is None):
            raise ValueError("give exactly one of 'target' or 'keyframes'")
        if self.keyframes is not None:
            times = [k.time_s for k in self.keyframes]
            if any(b <= a for a, b in zip(times, times[1:], strict=False)):
                raise ValueError("keyframes must have strictly increasing time_s")
        return self


class EffortValues(BaseModel):
    flow: float | None
    weight: float | None
    time: float | None


class SnippetReportRead(BaseModel):
    """One input snippet of a transfer report (``app.style.transfer.report``)."""

    model_config = ConfigDict(extra="allow")

    input_start: int
    input_end: int
    output_start: int
    output_end: int
    fragment: Any
    pair: list[Any]
    alpha: float | None
    predicted: EffortValues
    target: EffortValues = Field(description="the target the blend was chosen for")
    distance: float | None = Field(description="from the predicted Effort to ``target``")
    content_ssd: float | None
    far: bool
    requested_target: EffortValues | None = Field(
        None, description="the target asked for (``target`` unless clipped to the reach)"
    )
    reachable_min: EffortValues | None = Field(
        None, description="per factor the least predicted Effort of the candidates' blends"
    )
    reachable_max: EffortValues | None = Field(
        None, description="per factor the greatest predicted Effort of the candidates' blends"
    )
    target_distance: float | None = Field(
        None, description="distance of the requested target from the reachable set"
    )
    unreachable: bool = Field(
        False, description="target_distance exceeds the report's reach_tolerance"
    )


class TransferReportRead(BaseModel):
    """The report of a finished transfer; reports stored before a field existed lack it."""

    model_config = ConfigDict(extra="allow")

    snippets: list[SnippetReportRead]
    predicted: EffortValues
    output_frames: int
    input_frames: int
    warnings: list[str] = Field(default_factory=list)
    unreachable_snippets: list[int] = Field(
        default_factory=list, description="indices of the snippets whose target is out of reach"
    )
    reach_tolerance: float | None = None
    clip_to_reach: bool = False


class TransferRead(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    take_id: int = Field(validation_alias=AliasChoices("take_id", "input_take_id"))
    status: str
    target: dict[str, float] | None
    keyframes: list[dict[str, float]] | None
    result_take_id: int | None
    job_id: int | None
    report: TransferReportRead | None
    created_at: datetime


class TransferList(BaseModel):
    items: list[TransferRead]
    total: int


class TransferCreated(BaseModel):
    transfer: TransferRead
    job: JobRead


class TransferPreviewCreate(BaseModel):
    """A live preview: one target for the whole take, nothing stored."""

    model_config = ConfigDict(extra="forbid")

    take_id: int = Field(ge=1, le=2**31 - 1)
    target: EffortTarget
    clip_to_reach: bool = Field(
        False, description="as in ``POST /transfers``: clamp each snippet's target to its reach"
    )


class TransferPreview(BaseModel):
    """The take restyled by the active model, not saved (``POST /transfers`` saves one)."""

    take_id: int
    model_id: int
    target: EffortTarget
    clip_to_reach: bool
    segmentation_cached: bool = Field(
        description="the take's segmentation came from the API process's cache"
    )
    seconds: float = Field(description="server time of this preview")
    motion: MotionView = Field(description="as ``GET /takes/{id}/motion``")
    report: TransferReportRead
