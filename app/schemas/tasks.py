"""Typed payloads of the worker's tasks, checked when a job is enqueued.

Every task name in :data:`TASK_PAYLOADS` has a pydantic model: :func:`app.services.jobs.enqueue_job`
validates the payload against it (a bad payload is an :class:`app.errors.InvalidInput` at
enqueue time, naming the field, instead of a crash in the worker), stores its JSON form, and
the worker hands the task the validated model. Task names without a model (test tasks) take
their payload as a plain dict.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from app.errors import InvalidInput
from app.schemas.models import ModelKind
from app.style.vocabulary import ALPHA_RANGE

__all__ = [
    "BlendChunkPayload",
    "BlendGenerationPayload",
    "DemoPayload",
    "EmptyPayload",
    "EvaluationPayload",
    "EvaluationSplitsPayload",
    "LibraryImportPayload",
    "MatchingPayload",
    "NoopPayload",
    "RecomputeEstimatesPayload",
    "SsdRowsPayload",
    "TASK_PAYLOADS",
    "TaskPayload",
    "TrainPayload",
    "TransferPayload",
    "parse_payload",
]


class TaskPayload(BaseModel):
    """Base of every task payload: unknown fields are refused, values are immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    @classmethod
    def build(cls, **fields: Any) -> TaskPayload:
        """Validate ``fields``; :class:`InvalidInput` (not pydantic's error) when they do not
        fit, so a service passing bad arguments answers 422."""
        try:
            return cls.model_validate(fields)
        except ValidationError as exc:
            raise InvalidInput(f"bad {cls.__name__}: {_problems(exc)}") from None


def _problems(exc: ValidationError) -> str:
    return "; ".join(
        f"{'.'.join(str(p) for p in err['loc']) or 'payload'}: {err['msg']}"
        for err in exc.errors()
    )


class EmptyPayload(TaskPayload):
    """A task that takes no arguments (``datasets.export``, ``datasets.import``)."""


class RecomputeEstimatesPayload(TaskPayload):
    reason: str | None = None  # why the recompute was queued (migration 0004 says so)


class NoopPayload(TaskPayload):
    echo: Any = None


class MatchingPayload(TaskPayload):
    n_clusters: int | None = Field(None, ge=1, le=10_000)


class SsdRowsPayload(TaskPayload):
    ids: list[int] = Field(min_length=2)
    rows: tuple[int, int]
    skeleton_id: int


class BlendGenerationPayload(TaskPayload):
    strategy: Literal["active", "random"] = "random"
    count: int = Field(ge=1)
    alpha_min: float = Field(ALPHA_RANGE[0], ge=ALPHA_RANGE[0], le=ALPHA_RANGE[1])
    alpha_max: float = Field(ALPHA_RANGE[1], ge=ALPHA_RANGE[0], le=ALPHA_RANGE[1])
    seed: int = 0
    estimate: bool = False
    pair: tuple[int, int] | None = None


class BlendChunkPayload(BlendGenerationPayload):
    items: tuple[int, int]
    plan: list[tuple[int, int, float]]


class TrainPayload(TaskPayload):
    kind: ModelKind = "krr"
    model_params: dict[str, Any] | None = None


class EvaluationPayload(TaskPayload):
    evaluation_id: int
    splits: int = Field(ge=1)
    test_size: int  # checked against the labelled data by the service (409)
    seed: int = 0


class EvaluationSplitsPayload(TaskPayload):
    evaluation_id: int
    range: tuple[int, int]
    settings: dict[str, Any]
    Z: list[list[float]]
    E: list[list[float]]


class TransferPayload(TaskPayload):
    transfer_id: int
    model_id: int
    clip_to_reach: bool = False


class LibraryImportPayload(TaskPayload):
    directory: str  # absolute, checked under the library root at enqueue and at run time
    action_regex: str | None = None
    actions_csv: str | None = None  # absolute path of a CSV file,action
    batch_files: int = Field(50, ge=1, le=10_000)


class DemoPayload(TaskPayload):
    n_clusters: int = Field(ge=1)
    blends: int = Field(ge=1)
    seed: int = 0


#: Task name -> its payload model.
TASK_PAYLOADS: dict[str, type[TaskPayload]] = {
    "matching.run": MatchingPayload,
    "matching.ssd_rows": SsdRowsPayload,
    "blends.generate": BlendGenerationPayload,
    "blends.generate_chunk": BlendChunkPayload,
    "evaluations.run": EvaluationPayload,
    "evaluations.run_splits": EvaluationSplitsPayload,
    "demo.prepare": DemoPayload,
    "estimates.recompute": RecomputeEstimatesPayload,
    "models.train": TrainPayload,
    "transfers.run": TransferPayload,
    "datasets.export": EmptyPayload,
    "datasets.import": EmptyPayload,  # the zip waits in job_uploads
    "library.import": LibraryImportPayload,
    "jobs.noop": NoopPayload,
}


def parse_payload(kind: str, payload: Any) -> TaskPayload | dict[str, Any]:
    """``payload`` as the model of task ``kind`` (a dict for a task without one).

    Accepts a model instance of the right type, or a mapping. Raises :class:`InvalidInput`
    naming the task and every bad field.
    """
    model = TASK_PAYLOADS.get(kind)
    if model is None:
        if isinstance(payload, BaseModel):
            return payload.model_dump(mode="json")
        return dict(payload or {})
    if isinstance(payload, model):
        return payload
    if isinstance(payload, BaseModel):
        raise InvalidInput(
            f"task {kind} takes a {model.__name__} payload, got {type(payload).__name__}"
        )
    try:
        return model.model_validate(dict(payload or {}))
    except ValidationError as exc:
        raise InvalidInput(f"bad payload for task {kind}: {_problems(exc)}") from None
    except TypeError as exc:  # not a mapping
        raise InvalidInput(f"bad payload for task {kind}: {exc}") from None


def payload_json(payload: TaskPayload | dict[str, Any]) -> dict[str, Any]:
    """The JSON form stored in ``jobs.payload`` (fields that are None left out)."""
    if isinstance(payload, BaseModel):
        return payload.model_dump(mode="json", exclude_none=True)
    return dict(payload)
