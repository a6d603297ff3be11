"""Take and motion-view schemas."""

from __future__ import annotations

from datetime import datetime
from typing import Literal

from pydantic import BaseModel

from app.schemas.common import ItemList, ORMModel


class TakeRead(ORMModel):
    id: int
    name: str
    performer: str
    description: str
    fps: float
    n_frames: int
    skeleton_id: int
    source: Literal["upload", "demo", "transfer"]
    created_at: datetime


class TakeList(ItemList[TakeRead]):
    pass


class JointRead(BaseModel):
    name: str
    parent: int


class FootJoints(BaseModel):
    left: int
    right: int


class Contacts(BaseModel):
    left: list[int]
    right: list[int]


class MotionView(BaseModel):
    """World joint positions for the viewer: ``positions`` has n_frames * n_joints * 3
    floats, frame-major, in the file's length unit."""

    fps: float
    n_frames: int
    n_joints: int
    joints: list[JointRead]
    positions: list[float]
    contacts: Contacts | None = None
    foot_joints: FootJoints | None = None
