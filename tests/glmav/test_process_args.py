"""The process arguments glmav-sitl, glmav-autopilot and glmav-stack share (glmav.process_args):
each parser that has one of them gives it the same definition (default, type, choices, help,
metavar), the defaults are the documented ones, and the same command line parses to the same
values in each."""

from __future__ import annotations

import argparse

import pytest

from autopilot import server as autopilot_server
from autopilot.control import registry
from gcs_tools.stack import stack
from sitl import server as sitl_server

SHARED = {"--home": None, "--controller": None, "--preset": None, "--instance": 0,
          "--cpu": None, "--pair": "auto", "--spin-us": 0.0}
HAS = {"glmav-sitl": {"--home", "--instance", "--cpu", "--pair", "--spin-us"},
       "glmav-autopilot": set(SHARED),
       "glmav-stack up": {"--home", "--controller", "--preset"}}


def _stack_up() -> argparse.ArgumentParser:
    sub = next(a for a in stack.build_parser()._actions
               if isinstance(a, argparse._SubParsersAction))
    return sub.choices["up"]


PARSERS = {"glmav-sitl": sitl_server.build_parser(),
           "glmav-autopilot": autopilot_server.build_parser(),
           "glmav-stack up": _stack_up()}


def _action(ap: argparse.ArgumentParser, flag: str):
    return next((a for a in ap._actions if flag in a.option_strings), None)


def _definition(a) -> tuple:
    return a.default, a.type, a.choices and list(a.choices), a.metavar, a.help


@pytest.mark.parametrize("prog", PARSERS)
def test_each_program_has_its_shared_flags_with_the_documented_defaults(prog):
    ap = PARSERS[prog]
    have = {f for f in SHARED if _action(ap, f) is not None}
    assert have == HAS[prog]
    for flag in have:
        assert _action(ap, flag).default == SHARED[flag], flag


@pytest.mark.parametrize("flag", SHARED)
def test_a_shared_flag_is_defined_alike_wherever_it_is(flag):
    defs = {prog: _definition(_action(ap, flag)) for prog, ap in PARSERS.items()
            if _action(ap, flag) is not None}
    assert len(defs) >= 2
    if flag == "--preset":  # the one difference: the stack's autopilots fly robust by default
        a, s = defs["glmav-autopilot"], defs["glmav-stack up"]
        assert a[:4] == s[:4]
        assert "(default paper)" in a[4]
        assert s[4] == a[4].replace("(default paper)", f"(default {stack.AUTOPILOT_PRESET})")
        return
    assert len(set(map(repr, defs.values()))) == 1, defs


def test_the_same_command_line_gives_the_same_values():
    argv = ["--home", "47.1,8.2,400", "--instance", "3", "--cpu", "1", "--pair", "off",
            "--spin-us", "50"]
    sim = vars(PARSERS["glmav-sitl"].parse_args(argv))
    ap = vars(PARSERS["glmav-autopilot"].parse_args(argv))
    for k in ("home", "instance", "cpu", "pair", "spin_us"):
        assert sim[k] == ap[k], k
    assert (sim["instance"], sim["cpu"], sim["pair"], sim["spin_us"]) == (3, 1, "off", 50.0)
    law = ["--home", "47.1,8.2,400", "--controller", "pid", "--preset", "x.toml"]
    a = vars(PARSERS["glmav-autopilot"].parse_args(law))
    s = vars(PARSERS["glmav-stack up"].parse_args(law))
    assert [a[k] for k in ("home", "controller", "preset")] == \
        [s[k] for k in ("home", "controller", "preset")] == ["47.1,8.2,400", "pid", "x.toml"]


def test_controller_names_the_registry_and_bad_values_exit_2(capsys):
    for prog in ("glmav-autopilot", "glmav-stack up"):
        action = _action(PARSERS[prog], "--controller")
        # any name: a user's own law (module:Class, entry point) too; the registry refuses an
        # unknown one at start with one line (tests/autopilot/control/test_user_law.py)
        assert action.choices is None
        assert f"({', '.join(registry.names())}, or a law of your own" in action.help
    for prog in ("glmav-sitl", "glmav-autopilot"):
        with pytest.raises(SystemExit) as exc:
            PARSERS[prog].parse_args(["--pair", "sometimes"])
        assert exc.value.code == 2, prog
        assert "argument --pair: invalid choice: 'sometimes'" in capsys.readouterr().err
