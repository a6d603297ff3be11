"""Content matching and clusters."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class MatchingRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    n_clusters: int | None = Field(
        None, ge=1, le=10_000, description="number of content clusters; null chooses it"
    )


class ClusterRead(BaseModel):
    cluster: int
    fragment_ids: list[int]
    medoid_id: int | None
    actions: dict[str, int]


class ClusterList(BaseModel):
    items: list[ClusterRead]
    total: int
