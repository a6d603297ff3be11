"""Library import: the request that queues it and the result its job stores."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class LibraryImportCreate(BaseModel):
    """``POST /library/imports``: a directory below the configured library root."""

    model_config = ConfigDict(extra="forbid")

    directory: str = Field(
        min_length=1, max_length=4096,
        description="a directory under MOTIONSTYLE_LIBRARY_ROOT (relative to it, or absolute)",
    )
    action_regex: str | None = Field(
        None, max_length=1000,
        description="a regular expression searched in each file's path below the directory; "
        "its named group 'action' (and optionally 'performer') names the take's action",
    )
    actions_csv: str | None = Field(
        None, max_length=4096,
        description="a CSV 'file,action' (paths relative to the directory) under the root; "
        "instead of action_regex",
    )


class SkeletonGroup(BaseModel):
    skeleton_id: int
    takes: int = Field(description="takes of the imported directory on this skeleton")
    n_joints: int


class LibraryFailure(BaseModel):
    path: str = Field(description="the file's path below the directory")
    error: str


class LibraryImportResult(BaseModel):
    """What one run of an import did, and what the directory's library holds now.

    ``found``, ``imported``, ``changed``, ``skipped`` and ``failed`` count this run's files
    (``found = imported + skipped + failed``; ``changed`` of the imported were stored before
    with other bytes); ``skeletons``, ``actions`` and ``unmatched`` describe every file of the
    directory imported so far (this run and earlier ones). Lists stop at ``listed_max``
    entries; their counts are exact.
    """

    directory: str
    found: int
    imported: int
    changed: int
    skipped: int = Field(description="already imported with the same bytes")
    failed: int
    failures: list[LibraryFailure]
    skeletons: list[SkeletonGroup]
    actions: dict[str, int] = Field(description="action -> takes")
    unmatched: int = Field(description="imported files that got no action")
    unmatched_files: list[str]
    listed_max: int
