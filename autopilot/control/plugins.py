"""A user's own control law, by name: ``module:Class`` or an entry point of ``glmav.controllers``.

:mod:`autopilot.control.registry` looks a name up in its built-in table first and falls back to
:func:`resolve` here, so a law of your own flies wherever a built-in one does (glmav-paper,
scenario 5, glmav-autopilot / glmav-stack ``--controller``, campaign specs):

- ``mypkg.mylaw:MyLaw``: ``MyLaw`` of the importable module ``mypkg.mylaw`` (on sys.path, or
  under the current directory);
- ``mylaw``: the entry point ``mylaw`` of the group ``glmav.controllers`` of an installed
  package (``[project.entry-points."glmav.controllers"] mylaw = "mypkg.mylaw:MyLaw"``).

The class (the RotorPy pattern, docs/baselines.md has a template) meets
:class:`autopilot.control.contract.ControlLaw` and is built as ``MyLaw(vehicle, gains,
rate_hz)`` (``vehicle``: the NOMINAL model; ``rate_hz``: None for the gains' own rate). Its
gains come from a TOML file, ``--preset FILE`` or by default ``default_preset`` (a class
attribute, a path relative to the module's directory; else ``<module>.toml`` next to the module),
read by the class's ``load_gains(path)`` if it has one, else strictly into its ``Gains``
dataclass (``glmav.config.load_dataclass``; units in the key names, unknown keys an error) and
checked by the gains' ``validate()`` if they have one.

The registry sets the built law's ``name`` to the name it was selected by, checks it against the
contract at build (:func:`autopilot.control.contract.check_law`) and wraps it in
:class:`CheckedLaw`, which checks its first update (:func:`~autopilot.control.contract.
check_output`): a law with a wrong output, NaN, or that raises gets a :class:`ContractError`
naming it instead of a traceback from deep inside a flight.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import os
import sys
from collections.abc import Callable
from importlib import metadata
from pathlib import Path
from typing import Any

from autopilot.control.contract import ContractError, check_output
from glmav.config import ConfigError, load_dataclass
from glmav.params import VehicleParams

__all__ = ["ENTRY_POINT_GROUP", "CheckedLaw", "Plugin", "entry_point_names", "resolve"]

ENTRY_POINT_GROUP = "glmav.controllers"


def entry_point_names() -> tuple[str, ...]:
    """The laws installed packages register under :data:`ENTRY_POINT_GROUP`."""
    return tuple(sorted(ep.name for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)))


def _import_module(mod_name: str):
    """``import mod_name``, from sys.path and then from the current directory (a console
    script, unlike ``python -m``, does not put it on sys.path)."""
    try:
        return importlib.import_module(mod_name)
    except ModuleNotFoundError as exc:
        cwd = os.getcwd()
        top = mod_name.split(".")[0]
        if exc.name != top or cwd in sys.path or "" in sys.path:
            raise
        sys.path.append(cwd)
        return importlib.import_module(mod_name)


def _import(name: str) -> type:
    """The class of ``module:Class`` or of the entry point ``name`` (ValueError if neither)."""
    if ":" in name:
        mod_name, _, attr = name.partition(":")
        if not mod_name or not attr:
            raise ValueError(f"controller {name!r}: expected module:Class")
        try:
            mod = _import_module(mod_name)
        except ImportError as exc:
            raise ValueError(f"controller {name!r}: cannot import {mod_name!r} ({exc})") from None
        obj: Any = mod
        for part in attr.split("."):
            if not hasattr(obj, part):
                raise ValueError(f"controller {name!r}: module {mod_name!r} has no {attr!r}")
            obj = getattr(obj, part)
    else:
        eps = [ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP) if ep.name == name]
        if not eps:
            raise LookupError(name)
        try:
            obj = eps[0].load()
        except (ImportError, AttributeError) as exc:
            raise ValueError(f"controller {name!r}: entry point {eps[0].value!r} of "
                             f"{ENTRY_POINT_GROUP} does not load ({exc})") from None
    if not inspect.isclass(obj):
        raise ValueError(f"controller {name!r}: {obj!r} is not a class")
    return obj


class Plugin:
    """A user's law class as the registry's table holds a built-in one: ``load`` (preset file
    -> gains), ``make`` (name, vehicle, gains, rate_hz -> law) and its default preset."""

    def __init__(self, name: str, cls: type) -> None:
        self.name, self.cls = name, cls
        missing = [m for m in ("initial_state", "update") if not callable(getattr(cls, m, None))]
        if missing:
            raise ContractError(f"controller {name!r} breaks the ControlLaw contract: "
                                f"{cls.__name__} has no {', '.join(missing)}")
        gains_cls = getattr(cls, "Gains", None)
        self._loader: Callable[[Path], Any] | None = getattr(cls, "load_gains", None)
        if self._loader is None and not (isinstance(gains_cls, type)
                                         and dataclasses.is_dataclass(gains_cls)):
            raise ContractError(f"controller {name!r}: {cls.__name__} needs a Gains dataclass "
                                "or a load_gains(path) to read its TOML gains")
        self._gains_cls = gains_cls

    def preset_file(self) -> Path:
        """``default_preset`` next to the module, or ``<module>.toml``."""
        mod = inspect.getmodule(self.cls)
        src = getattr(mod, "__file__", None)
        if src is None:
            raise ValueError(f"controller {self.name!r}: its module has no file, so no default "
                             "preset; give --preset FILE")
        here = Path(src)
        rel = getattr(self.cls, "default_preset", None)
        return here.parent / rel if rel else here.with_suffix(".toml")

    def load(self, path: Path) -> Any:
        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"controller {self.name!r}: no gain file {path} (give --preset "
                              "FILE or put the default preset next to the module)")
        gains = self._loader(path) if self._loader is not None else \
            load_dataclass(self._gains_cls, path)
        check = getattr(gains, "validate", None)
        if callable(check):
            try:
                check()
            except ValueError as exc:
                raise ConfigError(f"{path}: {exc}") from None
        return gains

    def make(self, name: str, vehicle: VehicleParams, gains: Any, rate_hz: float | None) -> Any:
        try:
            law = self.cls(vehicle, gains, rate_hz)
        except (ValueError, TypeError) as exc:
            raise ContractError(f"controller {name!r}: {self.cls.__name__}(vehicle, gains, "
                                f"rate_hz) failed: {exc}") from None
        try:
            law.name = name
        except AttributeError:
            raise ContractError(f"controller {name!r}: the registry cannot set its name "
                                "attribute") from None
        return CheckedLaw(law, name)


def resolve(name: str) -> Plugin:
    """The plugin ``name`` (module doc); LookupError if it is neither ``module:Class`` nor an
    entry point, ValueError if it is one that does not load."""
    return Plugin(name, _import(name))


class CheckedLaw:
    """A user's law whose first ``initial_state`` and ``update`` are checked against the
    contract (module doc); everything else is the law's own (attributes pass through)."""

    def __init__(self, law: Any, name: str) -> None:
        self.law, self.name = law, name
        self.rate_hz, self.dt = law.rate_hz, law.dt
        self._started = self._checked = False

    def __getattr__(self, attr: str) -> Any:
        return getattr(self.__dict__["law"], attr)

    def initial_state(self, measurement, reference):
        if self._started:
            return self.law.initial_state(measurement, reference)
        try:
            state = self.law.initial_state(measurement, reference)
        except Exception as exc:  # the user's code: any error breaks the contract
            raise ContractError(f"controller {self.name!r} breaks the ControlLaw contract: "
                                f"initial_state raised {type(exc).__name__}: {exc}") from exc
        self._started = True
        return state

    def update(self, state, measurement, reference):
        if self._checked:
            return self.law.update(state, measurement, reference)
        try:
            result = self.law.update(state, measurement, reference)
        except Exception as exc:  # the user's code: any error breaks the contract
            raise ContractError(f"controller {self.name!r} breaks the ControlLaw contract: "
                                f"update raised {type(exc).__name__}: {exc}") from exc
        check_output(result, self.name)
        self._checked = True
        return result
