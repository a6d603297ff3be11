"""User and login schemas."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Literal

from pydantic import BaseModel, Field

from app.schemas.common import ItemList, ORMModel

Role = Literal["admin", "expert", "client"]
UserName = Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.@-]+$")]


class UserCreate(BaseModel):
    name: UserName
    role: Role


class UserRead(ORMModel):
    id: int
    name: str
    role: Role
    created_at: datetime


class SessionRead(BaseModel):
    user: UserRead | None = Field(description="the logged-in user, null when nobody is")


class UserCreated(BaseModel):
    user: UserRead
    token: str = Field(description="the API token; shown only in this answer")


class UserList(ItemList[UserRead]):
    pass


class LoginRequest(BaseModel):
    token: Annotated[str, Field(min_length=1, max_length=512)]
