"""Every control law by name: ``names()`` and ``build(name, vehicle, rate_hz)``.

A name is also the name of its gain preset, ``autopilot/presets/<name>.toml`` (strict TOML, units
in the key names). ``paper`` and ``robust`` are the paper's law (Eq. 45-46) with the published
and the project's gains; the others are the reconstructed baselines of the paper's §4.5
comparison (docs/controllers.md). ``vehicle`` is the NOMINAL model the law is designed on.
"""

from __future__ import annotations

from collections.abc import Callable
from importlib import resources
from pathlib import Path

from autopilot.control.contract import ControlLaw
from autopilot.control.controller import Controller
from autopilot.control.gains import load_gains
from glmav.params import VehicleParams

__all__ = ["build", "names", "preset_file"]


def _paper_law(name: str) -> Callable[[VehicleParams, float | None], ControlLaw]:
    def make(vehicle: VehicleParams, rate_hz: float | None) -> ControlLaw:
        return Controller(vehicle, load_gains(name), rate_hz, name=name)

    return make


_LAWS: dict[str, Callable[[VehicleParams, float | None], ControlLaw]] = {
    "paper": _paper_law("paper"),
    "robust": _paper_law("robust"),
}


def names() -> tuple[str, ...]:
    """The registered control laws, paper law first."""
    return tuple(_LAWS)


def _check(name: str) -> None:
    if name not in _LAWS:
        raise ValueError(f"unknown controller {name!r} (known: {', '.join(_LAWS)})")


def preset_file(name: str) -> Path:
    """The packaged gain preset of a controller."""
    _check(name)
    return Path(str(resources.files("autopilot").joinpath("presets", f"{name}.toml")))


def build(name: str, vehicle: VehicleParams, rate_hz: float | None = None) -> ControlLaw:
    """The control law ``name`` with its preset's gains, at ``rate_hz`` (default: the preset's).

    Raises ValueError for an unknown name (the message lists the known ones) and the law's own
    ValueError (e.g. UnstableRateError) when its gains do not suit the rate.
    """
    _check(name)
    return _LAWS[name](vehicle, rate_hz)
