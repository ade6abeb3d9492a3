"""``glmav-gcs``: the ground-station tools, one subcommand per module.

    glmav-gcs log --out flight.tlog          record telemetry (gcs_tools.logger)
    glmav-gcs review flight.tlog -o report   figures, metrics, HTML (gcs_tools.review)
    glmav-gcs plan mission.plan              validate a mission file (gcs_tools.plan)
    glmav-gcs bridge ...                     zenoh vehicles <-> UDP 14550/14540 (gcs_tools.bridge)

Each subcommand is a module with a pure function and a thin ``main(argv)``; this dispatcher only
picks the module, so ``glmav-gcs SUB --help`` is the module's own help.
"""

from __future__ import annotations

import importlib
import sys

SUBCOMMANDS = {
    "log": "gcs_tools.logger",
    "review": "gcs_tools.review",
    "plan": "gcs_tools.plan",
    "bridge": "gcs_tools.bridge",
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
    return int(importlib.import_module(SUBCOMMANDS[sub]).main(argv) or 0)


if __name__ == "__main__":
    sys.exit(main())
