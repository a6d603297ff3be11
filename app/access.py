"""Who may do what: the access table (route × role × owner) and the owner rules behind it.

Decided here, once:

- **admin**: every route, every row.
- **client**: uploads takes and requests transfers. A client reads the takes it uploaded,
  the results of its own transfers (``source = transfer``, owned by whoever requested the
  transfer) and the shared corpus (takes uploaded by an admin or seeded by the demo, never
  another client's and never a transfer result). Another client's take or transfer answers
  404, as if it did not exist; lists leave them out.
- **expert**: labels blind. An expert reads what the labelling queue hands it (the motion of
  fragments and blends at ``/labels/next``'s ``motion_url``), its own labels and the project
  settings; no takes, no transfers, no users.

``ACCESS`` lists every API route with the roles it admits (``None``: no login needed) and
its row scope: ``all`` (role check only), ``owner`` (the client rules above, enforced by
:func:`take_filter` / :func:`can_read_take` / :func:`can_read_transfer`, which the services
call) or ``self`` (the caller's own rows only). ``tests/api/test_access.py`` reads the table
and checks every route of the app against it for each role, and the owner rules with rows of
two clients and an admin.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from sqlalchemy import ColumnElement, and_, false, or_, select, true
from sqlalchemy.orm import Session

from app.models.takes import Take
from app.models.transfers import Transfer
from app.models.users import User

Scope = Literal["all", "owner", "self"]

ADMIN = frozenset({"admin"})
CLIENTS = frozenset({"client", "admin"})
EXPERTS = frozenset({"expert", "admin"})
EVERYONE = frozenset({"admin", "expert", "client"})


@dataclass(frozen=True)
class Rule:
    roles: frozenset[str] | None  # None: answered without a login
    scope: Scope = "all"


P = "/api/v1"
ACCESS: dict[str, Rule] = {
    f"POST {P}/auth/login": Rule(None),
    f"POST {P}/auth/logout": Rule(EVERYONE, "self"),
    f"GET {P}/auth/me": Rule(EVERYONE, "self"),
    f"GET {P}/auth/session": Rule(None, "self"),
    f"POST {P}/users": Rule(ADMIN),
    f"GET {P}/users": Rule(ADMIN),
    f"POST {P}/users/{{user_id}}/login-codes": Rule(ADMIN),
    f"GET {P}/users/{{user_id}}/tokens": Rule(ADMIN),
    f"POST {P}/users/{{user_id}}/tokens": Rule(ADMIN),
    f"POST {P}/users/{{user_id}}/tokens/{{token_id}}/rotate": Rule(ADMIN),
    f"POST {P}/users/{{user_id}}/tokens/{{token_id}}/revoke": Rule(ADMIN),
    f"GET {P}/project": Rule(EVERYONE),
    f"PUT {P}/project": Rule(ADMIN),
    f"GET {P}/anchors": Rule(EVERYONE),
    f"PUT {P}/anchors": Rule(ADMIN),
    # takes: a client's own uploads and results, plus the shared corpus
    f"POST {P}/takes": Rule(CLIENTS, "owner"),
    f"GET {P}/takes": Rule(CLIENTS, "owner"),
    f"GET {P}/takes/{{take_id}}": Rule(CLIENTS, "owner"),
    f"GET {P}/takes/{{take_id}}/bvh": Rule(CLIENTS, "owner"),
    f"GET {P}/takes/{{take_id}}/motion": Rule(CLIENTS, "owner"),
    f"GET {P}/takes/{{take_id}}/suggested-fragments": Rule(CLIENTS, "owner"),
    f"POST {P}/takes/{{take_id}}/fragments": Rule(ADMIN),
    f"POST {P}/takes/{{take_id}}/fragments/from-suggestions": Rule(ADMIN),
    # fragments and blends: the labelling material (the corpus)
    f"GET {P}/fragments": Rule(EVERYONE),
    f"GET {P}/fragments/{{fragment_id}}": Rule(EVERYONE),
    f"GET {P}/fragments/{{fragment_id}}/motion": Rule(EVERYONE),
    f"GET {P}/fragments/{{fragment_id}}/bvh": Rule(EVERYONE),
    f"DELETE {P}/fragments/{{fragment_id}}": Rule(ADMIN),
    f"POST {P}/blends/generate": Rule(ADMIN),
    f"GET {P}/blends": Rule(ADMIN),
    f"GET {P}/blends/{{blend_id}}": Rule(ADMIN),
    f"GET {P}/blends/{{blend_id}}/motion": Rule(EVERYONE),
    f"GET {P}/blends/{{blend_id}}/bvh": Rule(EVERYONE),
    # labels: an expert's own ratings
    f"GET {P}/labels/next": Rule(EXPERTS, "self"),
    f"POST {P}/labels/skip": Rule(EXPERTS, "self"),
    f"POST {P}/labels": Rule(EXPERTS, "self"),
    f"GET {P}/labels": Rule(EVERYONE, "self"),
    f"GET {P}/labels/agreement": Rule(ADMIN),
    f"PUT {P}/labels/{{label_id}}": Rule(EXPERTS, "self"),
    f"DELETE {P}/labels/{{label_id}}": Rule(EXPERTS, "self"),
    f"POST {P}/matching": Rule(ADMIN),
    f"GET {P}/clusters": Rule(EVERYONE),
    f"POST {P}/models/train": Rule(ADMIN),
    f"GET {P}/models": Rule(EVERYONE),
    f"GET {P}/models/{{model_id}}": Rule(EVERYONE),
    f"POST {P}/models/{{model_id}}/activate": Rule(ADMIN),
    f"GET {P}/models/{{model_id}}/curve": Rule(EVERYONE),
    f"POST {P}/evaluations": Rule(ADMIN),
    f"GET {P}/evaluations": Rule(EVERYONE),
    f"GET {P}/evaluations/{{evaluation_id}}": Rule(EVERYONE),
    f"GET {P}/evaluations/{{evaluation_id}}/chart.png": Rule(EVERYONE),
    # transfers: a client's own
    f"POST {P}/transfers": Rule(CLIENTS, "owner"),
    f"POST {P}/transfers/preview": Rule(CLIENTS, "owner"),
    f"GET {P}/transfers": Rule(CLIENTS, "owner"),
    f"GET {P}/transfers/{{transfer_id}}": Rule(CLIENTS, "owner"),
    f"GET {P}/transfers/{{transfer_id}}/bvh": Rule(CLIENTS, "owner"),
    f"POST {P}/dataset/export": Rule(ADMIN),
    f"GET {P}/dataset/export/{{job_id}}": Rule(ADMIN),
    f"POST {P}/dataset/import": Rule(ADMIN),
    f"GET {P}/jobs": Rule(EVERYONE, "self"),
    f"GET {P}/jobs/{{job_id}}": Rule(EVERYONE, "self"),
    f"POST {P}/jobs/{{job_id}}/cancel": Rule(EVERYONE, "self"),
    f"GET {P}/workers": Rule(ADMIN),
}


def rule(method: str, path: str) -> Rule:
    """The rule of ``"METHOD /api/v1/path"`` (KeyError for a route the table lacks)."""
    return ACCESS[f"{method.upper()} {path}"]


def _corpus() -> ColumnElement[bool]:
    """Takes shared with every client: not a transfer result, not uploaded by a client."""
    uploaded_by_client = Take.created_by_id.in_(select(User.id).where(User.role == "client"))
    return and_(Take.source != "transfer", or_(Take.created_by_id.is_(None),
                                               ~uploaded_by_client))


def take_filter(user: User) -> ColumnElement[bool]:
    """SQL condition on ``Take`` for the takes ``user`` may read."""
    if user.role == "admin":
        return true()
    if user.role == "client":
        return or_(Take.created_by_id == user.id, _corpus())
    return false()


def can_read_take(session: Session, user: User, take: Take) -> bool:
    if user.role == "admin":
        return True
    if user.role != "client":
        return False
    if take.created_by_id == user.id:
        return True
    if take.source == "transfer":
        return False
    if take.created_by_id is None:
        return True
    creator = session.get(User, take.created_by_id)
    return creator is None or creator.role != "client"


def can_read_transfer(user: User, transfer: Transfer) -> bool:
    return user.role == "admin" or (
        user.role == "client" and transfer.created_by_id == user.id
    )
