"""Replay files: one campaign run as a scenario file and two vehicle files the tools read.

:func:`write_replay` writes, for one run and controller, a directory with

- ``scenario.toml``: the run's world (sitl.scenario: seed, initial state, loads, wind, noise,
  sensors, duration) and flight plan (autopilot.navigation.flight_plan: start, reference), the
  format of ``glmav/scenarios/*.toml``;
- ``vehicle_true.toml`` (the simulator's vehicle) and ``vehicle_nominal.toml`` (the autopilot's);
- ``README.txt``: the commands that fly it alone through the SITL processes
  (``glmav-sitl --scenario scenario.toml --vehicle vehicle_true.toml`` and
  ``glmav-autopilot --scenario scenario.toml --vehicle vehicle_nominal.toml --controller NAME``)
  and through ``glmav-paper scenario.toml --controller NAME --vehicle-true vehicle_true.toml
  --vehicle-nominal vehicle_nominal.toml``.

Floats are written with ``repr`` (shortest round-trip form), so reading the files back gives the
very numbers the campaign flew (``tests/experiments/test_campaign.py`` reads them and flies them
again).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from experiments.campaign.engine import RunInput
from glmav.config import dump_toml, to_table


def _plain(v: Any) -> Any:
    if dataclasses.is_dataclass(v):
        return {k: _plain(x) for k, x in to_table(v).items()}
    if isinstance(v, dict):  # a nested table (to_table leaves its gusts' dataclasses)
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    return v





def scenario_table(run: RunInput) -> dict[str, Any]:
    """The scenario file of a run: world and flight plan (module doc)."""
    world = _plain(run.scenario)
    plan = _plain(run.plan)
    out = {"name": world.pop("name"), "description": world.pop("description")}
    plan.pop("name", None)
    plan.pop("description", None)
    plan.pop("home", None)  # shared with the world, identical
    wind = world.get("wind", {})
    if "gusts" in wind and not wind["gusts"]:
        del wind["gusts"]
    out.update(world)
    out.update(plan)
    return out


def write_replay(out_dir: Path, run: RunInput, controller: str, *, title: str = "") -> Path:
    """The replay directory of one run (module doc); returns it."""
    out_dir.mkdir(parents=True, exist_ok=True)
    sc = dataclasses.replace(run.scenario, name=out_dir.name,
                             description=title or run.scenario.description)
    run = dataclasses.replace(run, scenario=sc)
    (out_dir / "scenario.toml").write_text(
        "# One campaign run, replayable alone (experiments.campaign.replay).\n"
        + dump_toml(scenario_table(run)))
    (out_dir / "vehicle_true.toml").write_text(
        "# The simulator's TRUE vehicle of this run.\n" + dump_toml(_plain(run.vehicle_true)))
    (out_dir / "vehicle_nominal.toml").write_text(
        "# The autopilot's NOMINAL vehicle of this run.\n"
        + dump_toml(_plain(run.vehicle_nominal)))
    d = out_dir
    (out_dir / "README.txt").write_text(
        f"{title}\n\nThrough the SITL processes (lockstep over TCP; pick a free port P):\n"
        f"  glmav-sitl --scenario {d}/scenario.toml --vehicle {d}/vehicle_true.toml --port P &\n"
        f"  glmav-autopilot --scenario {d}/scenario.toml --vehicle {d}/vehicle_nominal.toml "
        f"--controller {controller} --sim-port P --no-gcs\n\n"
        f"In one process (figures and metrics.json):\n"
        f"  glmav-paper {d}/scenario.toml --controller {controller} "
        f"--vehicle-true {d}/vehicle_true.toml --vehicle-nominal {d}/vehicle_nominal.toml\n"
        f"  glmav-campaign --replay {d} --controller {controller}   (the campaign's scalar loop)"
        f"\n")
    return out_dir


def read_replay(replay_dir: Path) -> RunInput:
    """The RunInput of a replay directory, through the tools' own loaders."""
    from autopilot.navigation.flight_plan import load_flight_plan
    from glmav.params import load_vehicle
    from sitl.scenario import load_scenario

    d = Path(replay_dir)
    return RunInput(load_scenario(d / "scenario.toml"), load_flight_plan(d / "scenario.toml"),
                    load_vehicle(d / "vehicle_true.toml"),
                    load_vehicle(d / "vehicle_nominal.toml"))
