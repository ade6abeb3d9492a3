"""The command-line arguments the vehicle processes share, each defined once (its help, type and
default): ``glmav-sitl``, ``glmav-autopilot`` and ``glmav-stack`` add them to their parsers from
here, so that one flag means the same in each.

- :func:`add_home`: ``--home LAT,LON,ALT_M`` (all three);
- :func:`add_law`: ``--controller NAME`` and ``--preset GAINS`` (autopilot, stack);
- :func:`add_instance`: ``--instance I`` (simulator, autopilot; the stack numbers its vehicles
  from ``--first-instance``);
- :func:`add_placement`: ``--cpu``, ``--pair`` and ``--spin-us``, the lockstep pair's placement
  (simulator, autopilot; the stack places its pairs itself, :mod:`glmav.process`).

The control-law names come from the caller (``autopilot.control.registry.names()``): this layer
does not know the laws.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable

from glmav.mav.links import SIM_TCP_PORT

PAIR_CHOICES = ("auto", "off")


def add_home(ap: argparse.ArgumentParser) -> None:
    """``--home``: the home (GPS origin) instead of the scenario's ``[home]``."""
    ap.add_argument("--home", default=None, metavar="LAT,LON,ALT_M",
                    help="home (deg, deg, m AMSL) instead of the scenario's [home]; the "
                         "simulator and the autopilot of a vehicle need the same")


def add_law(ap: argparse.ArgumentParser, names: Iterable[str], *,
            default_preset: str = "paper") -> None:
    """``--controller`` (one of ``names``, or a user's own law: the registry checks the name and
    refuses an unknown one with a one-line error) and ``--preset``. Both default to None: without
    ``--controller`` the paper law flies with ``--preset`` (``default_preset`` when not given:
    the autopilot's is paper, the stack starts its autopilots with robust)."""
    ap.add_argument("--controller", default=None, metavar="NAME",
                    help=f"control law by name ({', '.join(names)}, or a law of your own as "
                         "module:Class or an entry point of glmav.controllers; default: the "
                         "paper law with --preset); reported as the read-only parameter "
                         "CTRL_LAW")
    ap.add_argument("--preset", default=None,
                    help=f"gains: paper, robust or a file for the paper law (default "
                         f"{default_preset}); with --controller, a gain file of that law")


def add_instance(ap: argparse.ArgumentParser) -> None:
    """``--instance``: the vehicle index."""
    ap.add_argument("--instance", type=int, default=0,
                    help=f"vehicle index i: system id 1 + i, PX4 ports + i (sim TCP "
                         f"{SIM_TCP_PORT} + i)")


def add_placement(ap: argparse.ArgumentParser) -> None:
    """``--spin-us``, ``--cpu`` and ``--pair``: where and how the lockstep pair runs
    (:mod:`glmav.process`)."""
    ap.add_argument("--spin-us", type=float, default=0.0,
                    help="poll the sim link this long (us) before blocking on it (lockstep "
                         "speed; default 0)")
    ap.add_argument("--cpu", type=int, default=None,
                    help="run on this CPU only (give the simulator and the autopilot the same "
                         "one: glmav.process)")
    ap.add_argument("--pair", choices=PAIR_CHOICES, default="auto",
                    help="auto (default): without --cpu and --spin-us, share one CPU with the "
                         "other process of the pair on this host (the CPU of the sim port, "
                         "glmav.process)")
