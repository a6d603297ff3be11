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
    token: str = Field(description="the API token (named 'default'); shown only in this answer")


class UserList(ItemList[UserRead]):
    pass


class LoginRequest(BaseModel):
    code: Annotated[
        str,
        Field(min_length=1, max_length=512, description="the one-time code of a login link"),
    ]


class LoginCodeRead(BaseModel):
    code: str = Field(description="the one-time login code; shown only in this answer")
    link: str = Field(description="the login link: the service's address + '#login=' + code")
    expires_at: datetime


class ApiTokenRead(ORMModel):
    id: int
    user_id: int
    name: str
    created_at: datetime
    expires_at: datetime | None
    revoked_at: datetime | None


class ApiTokenList(ItemList[ApiTokenRead]):
    pass


TokenName = Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.@ -]+$")]
MAX_TOKEN_DAYS = 3650


class ApiTokenCreate(BaseModel):
    name: TokenName = "default"
    expires_in_days: Annotated[int | None, Field(ge=1, le=MAX_TOKEN_DAYS)] = Field(
        None, description="days until the token stops working; null: until revoked"
    )


class ApiTokenRotate(BaseModel):
    expires_in_days: Annotated[int | None, Field(ge=1, le=MAX_TOKEN_DAYS)] = Field(
        None, description="days until the new token stops working; null: until revoked"
    )


class ApiTokenCreated(BaseModel):
    api_token: ApiTokenRead
    token: str = Field(description="the API token; shown only in this answer")
