"""SQLAlchemy tables. Every table module is imported here so ``Base.metadata`` is complete."""

from app.tables.auth import ApiToken, LoginCode, UserSession
from app.tables.base import Base
from app.tables.blends import Blend
from app.tables.dataset_exports import DatasetExport
from app.tables.evaluations import Evaluation
from app.tables.fragments import ContentMatch, Fragment
from app.tables.jobs import Job, SchedulerLock, WorkerHeartbeat
from app.tables.labels import (
    Label,
    LabelAssignment,
    LabelCount,
    LabelEvent,
    item_key,
    parse_item_key,
)
from app.tables.library import LibraryFile
from app.tables.project import Anchor, ProjectSettings
from app.tables.skeletons import SkeletonRow
from app.tables.takes import Take
from app.tables.trained_models import TrainedModel
from app.tables.transfers import Transfer
from app.tables.users import ROLES, User

__all__ = [
    "ROLES",
    "Anchor",
    "ApiToken",
    "Base",
    "Blend",
    "ContentMatch",
    "DatasetExport",
    "Evaluation",
    "Fragment",
    "Job",
    "Label",
    "LabelAssignment",
    "LabelCount",
    "LabelEvent",
    "LibraryFile",
    "LoginCode",
    "ProjectSettings",
    "SchedulerLock",
    "SkeletonRow",
    "Take",
    "TrainedModel",
    "Transfer",
    "User",
    "UserSession",
    "WorkerHeartbeat",
    "item_key",
    "parse_item_key",
]
