"""Label, next-item and agreement schemas."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Literal

from pydantic import BaseModel, Field

from app.schemas.common import DbId, Effort, EffortValues, ItemList, ItemRef, ItemType, ORMModel

TimeSpent = Annotated[float, Field(ge=0, le=86_400, allow_inf_nan=False)]


class LabelCreate(BaseModel):
    item_type: ItemType
    item_id: DbId
    flow: Effort
    weight: Effort
    time: Effort
    time_spent_s: TimeSpent | None = None


class SkipCreate(BaseModel):
    item_type: ItemType
    item_id: DbId


class LabelUpdate(BaseModel):
    flow: Effort
    weight: Effort
    time: Effort


class LabelRead(ORMModel):
    id: int
    item_type: ItemType
    item_id: int
    flow: float
    weight: float
    time: float
    source: Literal["expert", "estimate"]
    annotator_id: int | None
    time_spent_s: float | None
    version: int = Field(description="1 when stored, one more at every revision; send it as "
                         "If-Match to PUT /labels/{id} so an older copy cannot overwrite it")
    created_at: datetime
    updated_at: datetime


class LabelList(ItemList[LabelRead]):
    pass


class ClusterProgressRead(BaseModel):
    cluster: int
    labelled: int
    total: int


class ProgressRead(BaseModel):
    labelled: int
    total: int
    clusters: list[ClusterProgressRead]


class NextItemRead(BaseModel):
    item: ItemRef
    motion_url: str
    estimate: EffortValues | None
    progress: ProgressRead


class FactorAgreement(BaseModel):
    icc: float | None = Field(description="ICC(2,1) on the largest complete block")
    krippendorff_alpha: float | None = Field(description="interval metric, all ratings")
    n_items: int = Field(description="items rated by at least two experts")
    icc_items: int
    icc_raters: int


class RetestRead(BaseModel):
    flow: float | None
    weight: float | None
    time: float | None


class ExpertAgreement(BaseModel):
    annotator_id: int
    name: str
    n_labels: int
    n_repeats: int
    retest: RetestRead
    bias: RetestRead = Field(
        description="offset per factor removed from this expert's labels before training"
    )
    scale: RetestRead = Field(
        description="scale per factor this expert's labels are divided by before training"
    )
    n_shared: int = Field(description="items this expert shares with another expert")
    calibrated: bool = Field(
        description="false when too few shared items: labels are used uncorrected"
    )


class AgreementRead(BaseModel):
    factors: dict[str, FactorAgreement]
    experts: list[ExpertAgreement]
