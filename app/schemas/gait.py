"""Gait-cycle suggestions for a take, and accepting them as fragments."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, Field, model_validator

from app.schemas.fragments import MAX_FRAME, ActionName

GaitUnit = Literal["stride", "step"]
GaitFoot = Literal["auto", "both", "left", "right"]
Seconds = Annotated[float, Field(gt=0, le=60)]
MAX_RANGES = 1000


class SuggestedFragment(BaseModel):
    start: int
    end: int = Field(description="exclusive, the frame of the next heel strike")
    n_frames: int
    duration: float = Field(description="seconds")
    foot: str = Field(description="the foot whose heel strike starts the cycle")
    confidence: float = Field(description="0..1: regularity x alternation x progress")
    action_suggestion: str


class SuggestedFragmentList(BaseModel):
    take_id: int
    unit: GaitUnit
    foot: GaitFoot
    items: list[SuggestedFragment]
    total: int


class FrameRange(BaseModel):
    start: Annotated[int, Field(ge=0, le=MAX_FRAME)]
    end: Annotated[int, Field(ge=1, le=MAX_FRAME)]

    @model_validator(mode="after")
    def _ordered(self) -> FrameRange:
        if self.end <= self.start:
            raise ValueError(f"end ({self.end}) must be greater than start ({self.start})")
        return self


class FragmentsFromSuggestions(BaseModel):
    """Accept suggested gait cycles as fragments named ``action``.

    The suggestion options must be those the ranges were suggested with; ``ranges`` picks
    some of the suggestions (each must be one of them), null takes them all.
    """

    action: ActionName
    unit: GaitUnit = "stride"
    foot: GaitFoot = "auto"
    min_duration: Seconds | None = None
    max_duration: Seconds | None = None
    ranges: Annotated[list[FrameRange], Field(min_length=1, max_length=MAX_RANGES)] | None = None
