"""What a transfer reports: per snippet (`SnippetReport`) and for the whole output
(`TransferReport`), JSON-ready through ``to_dict``; `TransferResult` pairs the report with
the output motion.

Per snippet, next to the eq. 12 choice: the target asked for (``requested_target``;
``target`` is the one eq. 12 used, the same unless clipped to the reach), the per-factor
range its candidates' blends reach (``reachable_min`` / ``reachable_max``), the distance of
the requested target from that reachable set (``target_distance``) and ``unreachable``
when it exceeds the report's ``reach_tolerance`` (see `app.style.reach`); the whole report
lists those snippets in ``unreachable_snippets`` and in one of its ``warnings``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from app.motion.skeleton import Motion
from app.style.vocabulary import FACTORS

__all__ = ["SnippetReport", "TransferReport", "TransferResult"]


def _effort(values) -> dict | None:
    return None if values is None else dict(zip(FACTORS, values, strict=True))


@dataclass(frozen=True)
class SnippetReport:
    """What happened to one input snippet; see the module notes."""

    input_start: int
    input_end: int
    fragment: object
    pair: tuple
    alpha: float
    predicted: tuple[float, float, float]
    target: tuple[float, float, float]
    distance: float
    content_ssd: float
    far: bool
    output_start: int
    output_end: int
    requested_target: tuple[float, float, float] | None = None
    reachable_min: tuple[float, float, float] | None = None
    reachable_max: tuple[float, float, float] | None = None
    target_distance: float | None = None
    unreachable: bool = False

    def to_dict(self) -> dict:
        return {
            "input_start": self.input_start,
            "input_end": self.input_end,
            "fragment": self.fragment,
            "pair": list(self.pair),
            "alpha": self.alpha,
            "predicted": dict(zip(("flow", "weight", "time"), self.predicted, strict=True)),
            "target": dict(zip(("flow", "weight", "time"), self.target, strict=True)),
            "distance": self.distance,
            "content_ssd": self.content_ssd,
            "far": self.far,
            "output_start": self.output_start,
            "output_end": self.output_end,
            "requested_target": _effort(self.requested_target),
            "reachable_min": _effort(self.reachable_min),
            "reachable_max": _effort(self.reachable_max),
            "target_distance": self.target_distance,
            "unreachable": self.unreachable,
        }


@dataclass(frozen=True)
class TransferReport:
    """Report of a transfer (JSON-ready through `to_dict`)."""

    snippets: list[SnippetReport]
    predicted: tuple[float, float, float]
    output_frames: int
    input_frames: int
    timing: str
    join_speed_ratio: float
    foot_skating_before: float
    foot_skating_after: float
    match_threshold: float
    warnings: list[str]
    timings_s: dict[str, float]
    unreachable_snippets: list[int] = field(default_factory=list)
    reach_tolerance: float | None = None
    clip_to_reach: bool = False

    def to_dict(self) -> dict:
        return {
            "snippets": [s.to_dict() for s in self.snippets],
            "predicted": dict(zip(("flow", "weight", "time"), self.predicted, strict=True)),
            "output_frames": self.output_frames,
            "input_frames": self.input_frames,
            "timing": self.timing,
            "join_speed_ratio": self.join_speed_ratio,
            "foot_skating": {"before": self.foot_skating_before, "after": self.foot_skating_after},
            "match_threshold": self.match_threshold,
            "warnings": list(self.warnings),
            "timings_s": dict(self.timings_s),
            "unreachable_snippets": list(self.unreachable_snippets),
            "reach_tolerance": self.reach_tolerance,
            "clip_to_reach": self.clip_to_reach,
        }


@dataclass(frozen=True)
class TransferResult:
    motion: Motion
    report: TransferReport
