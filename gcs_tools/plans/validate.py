"""``glmav-gcs plan FILE...`` (``python -m gcs_tools.plans.validate``): validate mission files
(:func:`gcs_tools.plans.load.load_plan_file`) and print one line per file (items, frame, fence
areas, rally points); the first bad file prints ``FILE:LINE: field: problem`` and exits 2."""

from __future__ import annotations

import sys

from gcs_tools.plans.load import load_plan_file
from gcs_tools.plans.table import PlanError


def main(argv=None) -> int:
    """Validate the mission files of ``argv`` (module doc): 0, or 2 on the first error."""
    args = sys.argv[1:] if argv is None else list(argv)
    if not args:
        print("usage: python -m gcs_tools.plans.validate FILE...", file=sys.stderr)
        return 2
    for a in args:
        try:
            plan = load_plan_file(a)
        except PlanError as exc:
            print(exc, file=sys.stderr)
            return 2
        items = plan.items
        frame = next((it.frame for it in items if it.has_position), items[0].frame)
        extra = "".join(f", {n} {what}" for n, what in ((len(plan.fence), "fence areas"),
                                                       (len(plan.rally), "rally points")) if n)
        print(f"{a}: {len(items)} items, frame {frame}{extra}, OK")
    return 0


if __name__ == "__main__":
    sys.exit(main())
