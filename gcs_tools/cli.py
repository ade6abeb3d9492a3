"""``glmav-gcs``: the ground-station tools, one subcommand per module.

    glmav-gcs log --out flight.tlog            record telemetry (gcs_tools.logs.logger)
    glmav-gcs review flight.tlog -o report     figures, metrics, HTML (gcs_tools.logs.review)
    glmav-gcs plan mission.plan                validate a mission file (gcs_tools.plans.files)
    glmav-gcs bridge ...                       zenoh <-> UDP 14550/14540 (gcs_tools.stack.bridge)
    glmav-gcs upload FILE | download FILE | clear     missions (gcs_tools.vehicle.mission)
    glmav-gcs arm | disarm | takeoff ALT | land | mode NAME   (gcs_tools.vehicle.commands)
    glmav-gcs param list | get NAME | set NAME VALUE  parameters (gcs_tools.vehicle.param)
    glmav-gcs setpoint X Y Z [--yaw DEG] | --csv FILE offboard (gcs_tools.vehicle.setpoint)
    glmav-gcs fly FILE                         upload, arm, fly, land (gcs_tools.vehicle.fly)

The vehicle subcommands take --connect SPEC (default udpin:127.0.0.1:14540) and --timeout S;
exit 0 ok, 1 runtime failure (no vehicle, refused, not reached), 2 bad usage or bad file.

Each subcommand is a module with a pure function and a thin ``main(argv)`` (or ``module:function``
for modules serving several subcommands); this dispatcher only picks it, so
``glmav-gcs SUB --help`` is the module's own help.
"""

from __future__ import annotations

import importlib
import sys

SUBCOMMANDS = {
    "log": "gcs_tools.logs.logger",
    "review": "gcs_tools.logs.review",
    "plan": "gcs_tools.plans.files",
    "bridge": "gcs_tools.stack.bridge",
    "upload": "gcs_tools.vehicle.mission:upload_main",
    "download": "gcs_tools.vehicle.mission:download_main",
    "clear": "gcs_tools.vehicle.mission:clear_main",
    "arm": "gcs_tools.vehicle.commands:arm_main",
    "disarm": "gcs_tools.vehicle.commands:disarm_main",
    "takeoff": "gcs_tools.vehicle.commands:takeoff_main",
    "land": "gcs_tools.vehicle.commands:land_main",
    "mode": "gcs_tools.vehicle.commands:mode_main",
    "param": "gcs_tools.vehicle.param",
    "setpoint": "gcs_tools.vehicle.setpoint",
    "fly": "gcs_tools.vehicle.fly",
}


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__.strip())
        return 0 if argv else 2
    sub = argv.pop(0)
    if sub not in SUBCOMMANDS:
        print(f"glmav-gcs: unknown subcommand {sub!r} (known: {', '.join(SUBCOMMANDS)})",
              file=sys.stderr)
        return 2
    module, _, func = SUBCOMMANDS[sub].partition(":")
    return int(getattr(importlib.import_module(module), func or "main")(argv) or 0)


if __name__ == "__main__":
    sys.exit(main())
