"""``glmav-gcs``: the ground-station tools, one subcommand per module.

    glmav-gcs log --out flight.tlog          record telemetry (gcs_tools.logger)
    glmav-gcs review flight.tlog -o report   figures, metrics, HTML (gcs_tools.review)
    glmav-gcs plan mission.plan              validate a mission file (gcs_tools.plan)
    glmav-gcs bridge ...                     zenoh vehicles <-> UDP 14550/14540 (gcs_tools.bridge)
    glmav-gcs upload FILE | download FILE | clear       missions (gcs_tools.mission_cli)
    glmav-gcs arm | disarm | takeoff ALT | land | mode NAME   (gcs_tools.vehicle_cli)
    glmav-gcs param list | get NAME | set NAME VALUE    parameters (gcs_tools.param_cli)
    glmav-gcs setpoint X Y Z [--yaw DEG] | --csv FILE   offboard setpoints (gcs_tools.setpoint)
    glmav-gcs fly FILE                       upload, arm, fly the mission, land (gcs_tools.fly)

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
    "log": "gcs_tools.logger",
    "review": "gcs_tools.review",
    "plan": "gcs_tools.plan",
    "bridge": "gcs_tools.bridge",
    "upload": "gcs_tools.mission_cli:upload_main",
    "download": "gcs_tools.mission_cli:download_main",
    "clear": "gcs_tools.mission_cli:clear_main",
    "arm": "gcs_tools.vehicle_cli:arm_main",
    "disarm": "gcs_tools.vehicle_cli:disarm_main",
    "takeoff": "gcs_tools.vehicle_cli:takeoff_main",
    "land": "gcs_tools.vehicle_cli:land_main",
    "mode": "gcs_tools.vehicle_cli:mode_main",
    "param": "gcs_tools.param_cli",
    "setpoint": "gcs_tools.setpoint",
    "fly": "gcs_tools.fly",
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
