"""A mission file's content as one value: :class:`Plan` (mission items in SI, geofence shapes,
rally points, home), as every reader gives it (:mod:`gcs_tools.plans.load` picks the reader), and
the items as JSON-ready dicts (:func:`items_to_json`, e.g. for golden files)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

from glmav.mission import MissionItem

__all__ = ["FenceShape", "RallyPoint", "Plan", "items_to_json", "MissionItem"]


@dataclass(frozen=True)
class FenceShape:
    """A geofence area as drawn: ``kind`` "polygon" (``points`` = vertices) or "circle"
    (``points`` = (center,), ``radius_m``), (lat_deg, lon_deg) each; ``line`` in its file."""

    kind: str
    inclusion: bool
    points: tuple
    radius_m: float = 0.0
    line: int = 0


@dataclass(frozen=True)
class RallyPoint:
    """A rally point: degrees, altitude above home (m)."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    line: int = 0


@dataclass
class Plan:
    """A mission file's content: items, fence, rally points, home = (lat_deg, lon_deg, alt_m
    AMSL) or None (CSV, YAML)."""

    items: list[MissionItem]
    fence: list[FenceShape] = field(default_factory=list)
    rally: list[RallyPoint] = field(default_factory=list)
    home: tuple[float, float, float] | None = None
    file: str = ""


def _json_value(v):
    if isinstance(v, float) and math.isnan(v):
        return None
    if isinstance(v, tuple):
        return [_json_value(c) for c in v]
    return v


def items_to_json(items: list[MissionItem]) -> list[dict]:
    """Items as JSON-ready dicts (NaN -> None), e.g. for golden files."""
    return [{k: _json_value(v) for k, v in asdict(it).items()} for it in items]
