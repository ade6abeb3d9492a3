"""The simulator's *true* vehicle: where its packaged file is (``sitl/data/vehicle.toml``) and
how it is loaded (:func:`glmav.params.load_vehicle`, which knows the schema and nothing of where
the packages keep their files)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from glmav.params import VehicleParams, load_vehicle


def true_vehicle_path() -> Path:
    """The simulator's packaged true vehicle file."""
    return Path(str(resources.files("sitl").joinpath("data", "vehicle.toml")))


def load_true_vehicle(path: str | Path | None = None) -> VehicleParams:
    """The vehicle file ``path``, by default the simulator's true vehicle."""
    return load_vehicle(true_vehicle_path() if path is None else path)
