"""The autopilot's *nominal* vehicle model: where its packaged file is
(``autopilot/data/vehicle.toml``) and how it is loaded (:func:`glmav.params.load_vehicle`, which
knows the schema and nothing of where the packages keep their files)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from glmav.params import VehicleParams, load_vehicle


def nominal_vehicle_path() -> Path:
    """The autopilot's packaged nominal model file."""
    return Path(str(resources.files("autopilot").joinpath("data", "vehicle.toml")))


def load_nominal_vehicle(path: str | Path | None = None) -> VehicleParams:
    """The vehicle file ``path``, by default the autopilot's nominal model."""
    return load_vehicle(nominal_vehicle_path() if path is None else path)
