"""``glmav-gcs param list | get NAME | set NAME VALUE``: the vehicle's parameters.

``list`` prints ``NAME VALUE`` per line in the vehicle's index order; ``get`` prints the value;
``set`` prints the value the vehicle reports and exits 1 if the vehicle refused it (it answers a
refused PARAM_SET with the old value and a STATUSTEXT saying why, which is shown).
"""

from __future__ import annotations

import math
import sys
from argparse import ArgumentTypeError

from gcs_tools.vehicle.commands import UsageError, finite, link_parser, run, say
from gcs_tools.vehicle.messages import float32, param_id_bytes
from glmav.mav.units import f32_text


def format_params(params: dict[str, float]) -> list[str]:
    """``NAME VALUE`` lines, names padded to the longest one, values as REAL32 text."""
    width = max((len(n) for n in params), default=0)
    return [f"{name:<{width}} {f32_text(value)}" for name, value in params.items()]


def main(argv=None) -> int:
    p = link_parser("param", "list, read or set the vehicle's parameters")
    p.add_argument("action", choices=("list", "get", "set"), metavar="list|get|set")
    p.add_argument("operands", nargs="*", metavar="NAME [VALUE]")

    def prepare(a):
        want = {"list": 0, "get": 1, "set": 2}[a.action]
        if len(a.operands) != want:
            usage = {"list": "list", "get": "get NAME", "set": "set NAME VALUE"}[a.action]
            raise UsageError(f"usage: param {usage}")
        if a.action != "list":
            a.name = a.operands[0]
            param_id_bytes(a.name)
        if a.action == "set":
            try:
                a.value = finite(a.operands[1])
            except ArgumentTypeError as exc:
                raise UsageError(f"VALUE: {exc}") from None
            if math.isinf(float32(a.value)):
                raise UsageError(f"{a.value:g} does not fit a REAL32 parameter")

    def act(c, a, _):
        if a.action == "list":
            for line in format_params(c.params(max(a.timeout, 5.0))):
                say(line)
        elif a.action == "get":
            say(f32_text(c.param_get(a.name, a.timeout)))
        else:
            got = c.param_set(a.name, a.value, a.timeout)
            say(f"{a.name.upper()} = {f32_text(got)}")
        return 0
    return run(p, argv, act, prepare)


if __name__ == "__main__":
    sys.exit(main())
