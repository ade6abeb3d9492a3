"""Every control law by name: ``names()`` and ``build(name, vehicle, rate_hz)``.

A name is also the name of its gain preset, ``autopilot/presets/<name>.toml`` (strict TOML, units
in the key names). ``paper`` and ``robust`` are the paper's law (Eq. 45-46) with the published
and the project's gains; ``leso``, ``ftdo`` and ``pid`` are the reconstructed baselines of the
paper's §4.5 comparison and ``se3`` Lee et al.'s geometric law (:data:`RECONSTRUCTIONS`,
docs/controllers.md). ``vehicle`` is the NOMINAL model the law is designed on.
"""

from __future__ import annotations

from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any, NamedTuple

from autopilot.control.contract import ControlLaw
from autopilot.control.controller import Controller
from autopilot.control.ftdo import load_ftdo_gains, make_ftdo
from autopilot.control.gains import Gains, load_gains
from autopilot.control.leso import load_leso_gains, make_leso
from autopilot.control.pid import PidLaw, load_pid_gains
from autopilot.control.se3 import load_se3_gains, make_se3
from glmav.params import VehicleParams

__all__ = ["RECONSTRUCTIONS", "build", "build_with_gains", "load_preset", "names",
           "preset_file"]


def _paper(name: str, vehicle: VehicleParams, gains: Gains, rate_hz: float | None) -> ControlLaw:
    return Controller(vehicle, gains, rate_hz, name=name)


class _Law(NamedTuple):
    load: Callable[[Path], Any]  # preset file -> gains
    make: Callable[[str, VehicleParams, Any, float | None], ControlLaw]


_LAWS: dict[str, _Law] = {
    "paper": _Law(load_gains, _paper),
    "robust": _Law(load_gains, _paper),
    "leso": _Law(load_leso_gains, make_leso),
    "ftdo": _Law(load_ftdo_gains, make_ftdo),
    "pid": _Law(load_pid_gains, PidLaw),
    "se3": _Law(load_se3_gains, make_se3),
}

#: The reconstructed baselines (docs/controllers.md): to be marked as such wherever shown.
RECONSTRUCTIONS = ("leso", "ftdo", "pid", "se3")


def names() -> tuple[str, ...]:
    """The registered control laws, paper law first."""
    return tuple(_LAWS)


def _law(name: str) -> _Law:
    if name not in _LAWS:
        raise ValueError(f"unknown controller {name!r} (known: {', '.join(_LAWS)})")
    return _LAWS[name]


def preset_file(name: str) -> Path:
    """The packaged gain preset of a controller."""
    _law(name)
    return Path(str(resources.files("autopilot").joinpath("presets", f"{name}.toml")))


def load_preset(name: str, path: str | Path | None = None) -> Any:
    """The gains of controller ``name``: its packaged preset, or the TOML file ``path``."""
    return _law(name).load(preset_file(name) if path is None else Path(path))


def build_with_gains(name: str, vehicle: VehicleParams, gains: Any,
                     rate_hz: float | None = None) -> ControlLaw:
    """Controller ``name`` with explicit ``gains`` (of its preset's type)."""
    return _law(name).make(name, vehicle, gains, rate_hz)


def build(name: str, vehicle: VehicleParams, rate_hz: float | None = None) -> ControlLaw:
    """The control law ``name`` with its preset's gains, at ``rate_hz`` (default: the preset's).

    Raises ValueError for an unknown name (the message lists the known ones) and the law's own
    ValueError (e.g. UnstableRateError) when its gains do not suit the rate.
    """
    return build_with_gains(name, vehicle, load_preset(name), rate_hz)
