"""Every control law by name: ``names()``, ``build(name, vehicle, rate_hz)``, and :func:`select`,
the one reading of the ``--controller`` / ``--preset`` flags that every entry point uses.

A name is also the name of its gain preset, ``autopilot/presets/<name>.toml`` (strict TOML, units
in the key names). ``paper`` and ``robust`` are the paper's law (Eq. 45-46) with the published
and the project's gains; ``leso``, ``ftdo`` and ``pid`` are the reconstructed baselines of the
paper's §4.5 comparison and ``se3`` Lee et al.'s geometric law (:data:`RECONSTRUCTIONS`,
docs/baselines.md). ``vehicle`` is the NOMINAL model the law is designed on.

A name not in the built-in table is a user's own law (:mod:`autopilot.control.plugins`):
``module:Class`` or an entry point of the group ``glmav.controllers``; it flies wherever a
built-in one does. Every law is checked against the contract at build
(:func:`autopilot.control.contract.check_law`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from importlib import resources
from pathlib import Path
from typing import Any, NamedTuple

from autopilot.control import plugins
from autopilot.control.batch import BatchController, supports
from autopilot.control.batch_law import BatchLaw, CompiledLaw, KernelBatchLaw, NoBatchForm
from autopilot.control.contract import ControlLaw, check_law
from autopilot.control.controller import Controller
from autopilot.control.ftdo import load_ftdo_gains, make_ftdo
from autopilot.control.gains import Gains, load_gains
from autopilot.control.indi import load_indi_gains, make_indi
from autopilot.control.leso import load_leso_gains, make_leso
from autopilot.control.pid import PidLaw, load_pid_gains
from autopilot.control.se3 import load_se3_gains, make_se3
from glmav.distinct import per_distinct
from glmav.params import VehicleParams

__all__ = ["RECONSTRUCTIONS", "Selection", "build", "build_batch", "build_with_gains",
           "check_name", "is_builtin", "load_preset", "names", "preset_file", "select"]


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
    "indi": _Law(load_indi_gains, make_indi),
    "se3": _Law(load_se3_gains, make_se3),
}

#: The reconstructed baselines (docs/baselines.md): to be marked as such wherever shown.
RECONSTRUCTIONS = ("leso", "ftdo", "pid", "indi", "se3")


def names() -> tuple[str, ...]:
    """The registered control laws, paper law first."""
    return tuple(_LAWS)


def is_builtin(name: str) -> bool:
    """True for a law of the built-in table (:func:`names`), False for a user's own."""
    return name in _LAWS


def _plugin(name: str) -> plugins.Plugin:
    try:
        return plugins.resolve(name)
    except LookupError:
        raise ValueError(f"unknown controller {name!r} (known: {', '.join(_LAWS)}; or a law "
                         f"of your own as module:Class or an entry point of "
                         f"{plugins.ENTRY_POINT_GROUP})") from None


def _law(name: str) -> _Law:
    if name in _LAWS:
        return _LAWS[name]
    p = _plugin(name)
    return _Law(p.load, p.make)


def check_name(name: str) -> str:
    """``name`` if it names a law (built-in, ``module:Class`` or entry point), else the
    ValueError of an unknown one."""
    _law(name)
    return name


def preset_file(name: str) -> Path:
    """The packaged gain preset of a controller (a user's law: its default preset)."""
    if name not in _LAWS:
        return _plugin(name).preset_file()
    return Path(str(resources.files("autopilot").joinpath("presets", f"{name}.toml")))


def load_preset(name: str, path: str | Path | None = None) -> Any:
    """The gains of controller ``name``: its packaged preset, or the TOML file ``path``."""
    return _law(name).load(preset_file(name) if path is None else Path(path))


def build_with_gains(name: str, vehicle: VehicleParams, gains: Any,
                     rate_hz: float | None = None) -> ControlLaw:
    """Controller ``name`` with explicit ``gains`` (of its preset's type), checked against the
    contract (ContractError, a ValueError, naming it)."""
    law = _law(name).make(name, vehicle, gains, rate_hz)
    check_law(law, name)
    return law


def build(name: str, vehicle: VehicleParams, rate_hz: float | None = None) -> ControlLaw:
    """The control law ``name`` with its preset's gains, at ``rate_hz`` (default: the preset's).

    Raises ValueError for an unknown name (the message lists the known ones) and the law's own
    ValueError (e.g. UnstableRateError) when its gains do not suit the rate.
    """
    return build_with_gains(name, vehicle, load_preset(name), rate_hz)


def build_batch(name: str, vehicles: Sequence[VehicleParams], gains: Any,
                rate_hz: float | None = None) -> BatchLaw:
    """Controller ``name`` with ``gains`` over N runs, run i on the NOMINAL ``vehicles[i]``
    (:mod:`autopilot.control.batch_law`): the paper law's :class:`BatchController` for the
    presets it covers, else :class:`KernelBatchLaw` over the scalar laws when the law is a
    :class:`CompiledLaw` (every built-in baseline; a user's law that provides a kernel).
    Raises :class:`NoBatchForm` for a law or preset without a batched form."""
    if not vehicles:
        raise ValueError("build_batch: no runs")
    if isinstance(gains, Gains) and name in _LAWS and _LAWS[name].make is _paper:
        if not supports(gains):
            raise NoBatchForm(f"{name}: the batched paper law is output feedback with the "
                              "exact allocation only")
        return BatchController(vehicles, gains, rate_hz, name=name)
    # equal nominal vehicles share one law (the runs of a chunk mostly share one vehicle)
    laws = per_distinct(vehicles, lambda v: build_with_gains(name, v, gains, rate_hz))
    if not isinstance(laws[0], CompiledLaw):
        raise NoBatchForm(f"{name}: the law has no compiled per-vehicle update "
                          "(autopilot.control.batch_law.CompiledLaw)")
    return KernelBatchLaw(laws)


#: the paper law's own preset names (a ``--preset`` of the paper law may be one of them)
PAPER_PRESETS = ("paper", "robust")


class Selection(NamedTuple):
    """A law chosen by :func:`select`: its registry name, its gains (of its preset's type) and a
    label for file names and reports (the preset's stem, or the name, or ``name-stem``)."""

    name: str
    gains: Any
    label: str

    def build(self, vehicle: VehicleParams, rate_hz: float | None = None,
              gains: Any = None) -> ControlLaw:
        """The law on the NOMINAL ``vehicle``, with the selected gains (or ``gains``, e.g. those
        a parameter file overrides), at ``rate_hz`` (default: the gains')."""
        return build_with_gains(self.name, vehicle, self.gains if gains is None else gains,
                                rate_hz)

    def build_batch(self, vehicles: Sequence[VehicleParams], rate_hz: float | None = None
                    ) -> BatchLaw:
        """The law over N runs on the NOMINAL ``vehicles`` (:func:`build_batch`; raises
        :class:`autopilot.control.batch_law.NoBatchForm` when it has no batched form)."""
        return build_batch(self.name, vehicles, self.gains, rate_hz)


def select(name: str | None = None, preset: str | Path | None = None) -> Selection:
    """The law of the ``--controller NAME`` / ``--preset P`` flags (glmav-autopilot, glmav-stack,
    glmav-paper, the campaigns):

    - no name: the paper law with preset P, ``paper`` (default), ``robust`` or a gain file of
      the paper law; named ``robust`` for the robust preset, ``paper`` otherwise;
    - a name: that law with its packaged preset, or with P as a gain file of it (the paper law
      also takes ``paper`` or ``robust`` as P); a user's own law (``module:Class``, entry point)
      with its default preset or P.

    Raises ValueError for an unknown name and ConfigError (a ValueError) for a bad gain file.
    """
    if name is None:
        preset = "paper" if preset is None else preset
        law = "robust" if preset == "robust" else "paper"
        return Selection(law, load_gains(preset), Path(preset).stem)
    label = name if name in _LAWS else name.replace(":", "-")  # a file-name part
    if preset is None:
        return Selection(name, load_preset(name), label)
    if name in PAPER_PRESETS:
        gains = load_gains(preset)
    else:
        gains = load_preset(name, preset)
    return Selection(name, gains, f"{label}-{Path(preset).stem}")
