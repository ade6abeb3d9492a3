"""Mission files -> a validated :class:`~gcs_tools.plans.plan.Plan`: :func:`load_plan_file`
picks the reader by suffix (``.plan``/``.json`` :mod:`gcs_tools.plans.qgc_plan`, ``.waypoints``
:mod:`gcs_tools.plans.waypoints`, ``.csv`` :mod:`gcs_tools.plans.csv_missions`, ``.yaml``/``.yml``
:mod:`gcs_tools.plans.yaml_missions`), :func:`load_plan` gives the mission items.

Validation (everything is checked before anything is sent; the first problem raises
:class:`PlanError` with one line ``FILE:LINE: field: problem``, LINE being the item's line): each
item by :func:`glmav.mission.make_mavlink_item` / :func:`glmav.mission.make_item` (supported
commands and frames, positions, altitude, parameters: the rules are in :mod:`glmav.mission`); per
mission: at least one item, :func:`glmav.mission.mission_problem`, no duplicate sequence numbers
(``doJumpId`` or ``seq``); the fence as the vehicle checks it (:func:`glmav.fence.areas_from_items`)
and the mission's path inside it (:func:`gcs_tools.plans.geofence.check_fence`: the distance and
the fence in the message).
"""

from __future__ import annotations

from pathlib import Path

from gcs_tools.plans.csv_missions import parse_csv
from gcs_tools.plans.plan import Plan
from gcs_tools.plans.qgc_plan import parse_qgc_plan_file
from gcs_tools.plans.table import PlanError
from gcs_tools.plans.waypoints import parse_waypoints
from gcs_tools.plans.yaml_missions import parse_yaml
from glmav.mission import MissionItem


def load_plan_file(path) -> Plan:
    """Parse and validate a mission file by its suffix: ``.plan`` (or ``.json``), ``.waypoints``,
    ``.csv``, ``.yaml``."""
    p = Path(path)
    if not p.is_file():
        raise PlanError(p, 0, "file", "not found")
    suffix = p.suffix.lower()
    if suffix in (".plan", ".json"):
        return parse_qgc_plan_file(p)
    if suffix == ".waypoints":
        return parse_waypoints(p)
    if suffix == ".csv":
        return Plan(parse_csv(p), file=str(p))
    if suffix in (".yaml", ".yml"):
        return Plan(parse_yaml(p), file=str(p))
    raise PlanError(p, 0, "file", f"unknown mission file type {suffix!r} "
                                  "(use .plan, .waypoints, .csv or .yaml)")


def load_plan(path) -> list[MissionItem]:
    """The validated mission items of a mission file (:func:`load_plan_file`)."""
    return load_plan_file(path).items
