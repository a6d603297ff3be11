"""SQLAlchemy tables. Every table module is imported here so ``Base.metadata`` is complete."""

from app.models.auth import ApiToken, LoginCode, UserSession
from app.models.base import Base
from app.models.blends import Blend
from app.models.dataset_exports import DatasetExport
from app.models.evaluations import Evaluation
from app.models.fragments import ContentMatch, Fragment
from app.models.jobs import Job, SchedulerLock, WorkerHeartbeat
from app.models.labels import (
    Label,
    LabelAssignment,
    LabelCount,
    LabelEvent,
    item_key,
    parse_item_key,
)
from app.models.library import LibraryFile
from app.models.project import Anchor, ProjectSettings
from app.models.skeletons import SkeletonRow
from app.models.takes import Take
from app.models.trained_models import TrainedModel
from app.models.transfers import Transfer
from app.models.users import ROLES, User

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
