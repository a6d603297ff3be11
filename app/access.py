"""Who may do what: the access table (route × role × owner) and the owner rules behind it.

Decided here, once:

- **admin**: every route, every row.
- **client**: uploads takes and requests transfers. A client reads the takes it uploaded,
  the results of its own transfers (``source = transfer``, owned by whoever requested the
  transfer) and the shared corpus (takes uploaded by an admin or seeded by the demo, never
  another client's and never a transfer result). Another client's take or transfer answers
  404, as if it did not exist; lists leave them out. Fragments follow their take (a client
  lists and reads the fragments of the takes it may read), blends are not a client's. A
  client's jobs are its own: another user's job answers 404.
- **expert**: labels blind. An expert reads the motion (``/motion``, ``/bvh``) of an item only
  while the labelling queue hands it to them or after it did (their open or completed
  ``label_assignments`` row of that item, one lookup in ``ix_label_assignments_annotator_item``),
  and of a reference clip (anchor) while the project shows anchors; any other item answers
  404, as if it did not exist. Experts list no fragments, blends, clusters, models,
  evaluations, transfers or takes (403), read no fragment or blend record (only the queue's
  ``motion_url``) and start no jobs, so ``/jobs`` is refused to them (403). Their own labels
  and the project settings they read.

``ACCESS`` lists every API route with the roles it admits (``None``: no login needed) and
its row scope: ``all`` (role check only), ``owner`` (the client rules above, enforced by
:func:`take_filter` / :func:`can_read_take` / :func:`can_read_transfer` /
:func:`fragment_filter` / :func:`can_read_fragment`, which the services call), ``self``
(the caller's own rows only: :func:`job_filter` / :func:`can_read_job` for jobs) or ``item``
(the motion of a labelling item: :func:`can_read_item`). ``tests/api/test_access.py`` reads
the table and checks every route of the app against it for each role, and the owner rules
with rows of two clients, an expert and an admin.

One rule for rows, used by every service:

- **the caller** is the signed-in :class:`~app.tables.users.User`, passed to the service as
  ``user``; a service never takes a role flag (``is_admin``) and never assumes an admin.
  Work that runs for nobody in particular (worker tasks, the CLI) calls the unchecked
  functions (``get_take``, ``get_job``, ``load_item_motion``...), never a checked one with a
  made-up caller.
- **the owner check** is :func:`owns` (one row) / :func:`owned_by` (SQL): an admin owns
  every row, anyone else the rows whose owner column (``created_by_id``, a label's
  ``annotator_id``) is their id. The rules above are built on it.
- **"not yours" is 404**: :func:`require` raises the same :class:`~app.errors.NotFound` as
  for a missing row, so a caller cannot tell another user's row from none. 403 means only
  "your role may not use this route" (the table).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from sqlalchemy import ColumnElement, Integer, String, and_, bindparam, false, or_, select, true
from sqlalchemy.orm import Session

from app.errors import NotFound
from app.tables.fragments import Fragment
from app.tables.jobs import Job
from app.tables.labels import LabelAssignment, item_key
from app.tables.project import PROJECT_ROW_ID, Anchor, ProjectSettings
from app.tables.takes import Take
from app.tables.transfers import Transfer
from app.tables.users import User

Scope = Literal["all", "owner", "self", "item"]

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
    # fragments and blends: the labelling material (the corpus). Records and lists are not
    # an expert's (blind); the motion of an item is, while the queue hands it to them
    f"GET {P}/fragments": Rule(CLIENTS, "owner"),
    f"GET {P}/fragments/{{fragment_id}}": Rule(CLIENTS, "owner"),
    f"GET {P}/fragments/{{fragment_id}}/motion": Rule(EVERYONE, "item"),
    f"GET {P}/fragments/{{fragment_id}}/bvh": Rule(EVERYONE, "item"),
    f"DELETE {P}/fragments/{{fragment_id}}": Rule(ADMIN),
    f"POST {P}/blends/generate": Rule(ADMIN),
    f"GET {P}/blends": Rule(ADMIN),
    f"GET {P}/blends/{{blend_id}}": Rule(ADMIN),
    f"GET {P}/blends/{{blend_id}}/motion": Rule(EXPERTS, "item"),
    f"GET {P}/blends/{{blend_id}}/bvh": Rule(EXPERTS, "item"),
    # labels: an expert's own ratings
    f"GET {P}/labels/next": Rule(EXPERTS, "self"),
    f"POST {P}/labels/skip": Rule(EXPERTS, "self"),
    f"POST {P}/labels": Rule(EXPERTS, "self"),
    f"GET {P}/labels": Rule(EVERYONE, "self"),
    f"GET {P}/labels/agreement": Rule(ADMIN),
    f"PUT {P}/labels/{{label_id}}": Rule(EXPERTS, "self"),
    f"DELETE {P}/labels/{{label_id}}": Rule(EXPERTS, "self"),
    f"POST {P}/matching": Rule(ADMIN),
    f"GET {P}/clusters": Rule(CLIENTS),
    f"POST {P}/models/train": Rule(ADMIN),
    f"GET {P}/models": Rule(CLIENTS),
    f"GET {P}/models/{{model_id}}": Rule(CLIENTS),
    f"POST {P}/models/{{model_id}}/activate": Rule(ADMIN),
    f"GET {P}/models/{{model_id}}/curve": Rule(CLIENTS),
    f"POST {P}/evaluations": Rule(ADMIN),
    f"GET {P}/evaluations": Rule(CLIENTS),
    f"GET {P}/evaluations/{{evaluation_id}}": Rule(CLIENTS),
    f"GET {P}/evaluations/{{evaluation_id}}/chart.png": Rule(CLIENTS),
    # transfers: a client's own
    f"POST {P}/transfers": Rule(CLIENTS, "owner"),
    f"POST {P}/transfers/preview": Rule(CLIENTS, "owner"),
    f"GET {P}/transfers": Rule(CLIENTS, "owner"),
    f"GET {P}/transfers/{{transfer_id}}": Rule(CLIENTS, "owner"),
    f"GET {P}/transfers/{{transfer_id}}/bvh": Rule(CLIENTS, "owner"),
    f"POST {P}/dataset/export": Rule(ADMIN),
    f"GET {P}/dataset/export/{{job_id}}": Rule(ADMIN),
    f"POST {P}/dataset/import": Rule(ADMIN),
    f"POST {P}/library/imports": Rule(ADMIN),
    # jobs: an admin's are every job; a client's its own (experts start none)
    f"GET {P}/jobs": Rule(CLIENTS, "self"),
    f"GET {P}/jobs/{{job_id}}": Rule(CLIENTS, "self"),
    f"POST {P}/jobs/{{job_id}}/cancel": Rule(CLIENTS, "self"),
    f"GET {P}/workers": Rule(ADMIN),
}


def rule(method: str, path: str) -> Rule:
    """The rule of ``"METHOD /api/v1/path"`` (KeyError for a route the table lacks)."""
    return ACCESS[f"{method.upper()} {path}"]


def owns(user: User, owner_id: int | None) -> bool:
    """The owner check: an admin owns every row, anyone else the rows whose owner column
    holds their id (a row owned by nobody is an admin's only)."""
    return user.role == "admin" or (owner_id is not None and owner_id == user.id)


def owned_by(user: User, owner_column: ColumnElement[int | None]) -> ColumnElement[bool]:
    """:func:`owns` as an SQL condition on ``owner_column`` (for lists)."""
    return true() if user.role == "admin" else owner_column == user.id


def sees_hidden_repeats(user: User) -> bool:
    """Whether ``user`` may list the hidden test-retest repeats (an expert must not learn
    which clips were shown twice): admins only."""
    return user.role == "admin"


def require(allowed: bool, not_found: str) -> None:
    """The answer to "not yours": :class:`NotFound` with the message a missing row gets
    (``not_found``), so another user's row cannot be told from no row."""
    if not allowed:
        raise NotFound(not_found)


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
        return or_(owned_by(user, Take.created_by_id), _corpus())
    return false()


def can_read_take(session: Session, user: User, take: Take) -> bool:
    if user.role == "admin":
        return True
    if user.role != "client":
        return False
    if owns(user, take.created_by_id):
        return True
    if take.source == "transfer":
        return False
    if take.created_by_id is None:
        return True
    creator = session.get(User, take.created_by_id)
    return creator is None or creator.role != "client"


def transfer_filter(user: User) -> ColumnElement[bool]:
    """SQL condition on ``Transfer`` for the transfers ``user`` may read: their own (an
    admin: every one; experts request none)."""
    return owned_by(user, Transfer.created_by_id) if user.role in CLIENTS else false()


def can_read_transfer(user: User, transfer: Transfer) -> bool:
    return user.role in CLIENTS and owns(user, transfer.created_by_id)


def fragment_filter(user: User) -> ColumnElement[bool]:
    """SQL condition on ``Fragment`` for the fragments ``user`` may list: those of the takes
    it may read (clients), every one (admins), none (experts: they get items from the queue)."""
    if user.role == "admin":
        return true()
    if user.role == "client":
        return Fragment.take_id.in_(select(Take.id).where(take_filter(user)))
    return false()


def can_read_fragment(session: Session, user: User, fragment: Fragment) -> bool:
    """The fragment record (and, for a client, its motion): the rule of its take."""
    if user.role == "admin":
        return True
    if user.role != "client":
        return False
    take = session.get(Take, fragment.take_id)
    return take is not None and can_read_take(session, user, take)


# the labelling hot path: the page fetches ``motion_url`` right after ``GET /labels/next``;
# one probe of the (annotator_id, item_key) index
_HANDED_TO = (
    select(LabelAssignment.id)
    .where(
        LabelAssignment.annotator_id == bindparam("user_id", type_=Integer),
        LabelAssignment.item_key == bindparam("key", type_=String),
    )
    .limit(1)
)
_ANCHOR_OF = select(Anchor.id).where(Anchor.item_key == bindparam("key", type_=String)).limit(1)


def handed_to(session: Session, user: User, item_type: str, item_id: int) -> bool:
    """Whether ``GET /labels/next`` handed the item to ``user`` (open, completed or skipped)."""
    params = {"user_id": user.id, "key": item_key(item_type, item_id)}
    return session.connection().scalar(_HANDED_TO, params) is not None


def anchors_shown_to(session: Session, user: User) -> bool:
    """Whether ``user`` sees the reference clips (anchors): an admin always, anyone else
    while the project shows anchors."""
    if user.role == "admin":
        return True
    settings = session.get(ProjectSettings, PROJECT_ROW_ID)
    return settings is None or bool(settings.show_anchors)


def estimates_shown_to(session: Session, user: User) -> bool:
    """Whether ``user`` sees the machine Effort estimates of items: an admin always, anyone
    else while the project shows them (off until an admin turns them on)."""
    if user.role == "admin":
        return True
    settings = session.get(ProjectSettings, PROJECT_ROW_ID)
    return settings is not None and bool(settings.show_estimates)


def shown_anchor(session: Session, item_type: str, item_id: int) -> bool:
    """Whether the item is a reference clip (anchor) and the project shows anchors."""
    settings = session.get(ProjectSettings, PROJECT_ROW_ID)
    if settings is not None and not settings.show_anchors:
        return False
    return session.connection().scalar(
        _ANCHOR_OF, {"key": item_key(item_type, item_id)}
    ) is not None


def can_read_item(session: Session, user: User, item_type: str, item_id: int) -> bool:
    """The motion of a labelling item (``/fragments/{id}/motion``, ``/blends/{id}/bvh``...).

    Admins: every item. Experts: an item the queue handed them, or a shown anchor. Clients:
    a fragment of a take they may read, never a blend. The caller answers 404 otherwise."""
    if user.role == "admin":
        return True
    if user.role == "expert":
        return handed_to(session, user, item_type, item_id) or shown_anchor(
            session, item_type, item_id
        )
    if user.role == "client" and item_type == "fragment":
        fragment = session.get(Fragment, item_id)
        return fragment is not None and can_read_fragment(session, user, fragment)
    return False


def job_filter(user: User) -> ColumnElement[bool]:
    """SQL condition on ``Job`` for the jobs ``user`` sees: an admin every job, anyone else
    the jobs they started."""
    return owned_by(user, Job.created_by_id)


def can_read_job(user: User, job: Job) -> bool:
    return owns(user, job.created_by_id)
