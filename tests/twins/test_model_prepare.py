"""sitl.model._prepare's one-entry command memo: the same numbers as computing afresh."""

from __future__ import annotations

import math

import numpy as np

from glmav.params import load_vehicle
from glmav.signals import ActuatorCommand
from sitl import model

C = model.model_constants(load_vehicle())
ENV = model.Environment((1.0, -0.5, 0.2), (1e-3, 0.0, -2e-3), (0.0, 0.0, 0.0))


def _fresh(u, env):
    o1, o2, thrust, tau, v_r, f_wr, cols = model._prepare_command(u, C)
    m_ext = env.moment_frd
    return (o1, o2, thrust, model.total_moment(tau, m_ext), v_r, f_wr, cols, m_ext,
            env.force_ned if any(env.force_ned) else None,
            env.wind_ned if any(env.wind_ned) else None)


def _same(a, b) -> bool:
    """Equal, and zeros of the same sign (repr tells -0.0 from 0.0)."""
    return repr(a) == repr(b)


def test_memo_hits_and_misses_give_the_fresh_numbers():
    rng = np.random.default_rng(4)
    cmds = [ActuatorCommand(*(float(v) for v in rng.uniform(-0.1, 700.0, 4))) for _ in range(20)]
    cmds += [ActuatorCommand(400.0, 410.0, 0.0, 0.0), ActuatorCommand(400.0, 410.0, -0.0, -0.0)]
    for u in cmds:
        for env in (ENV, model.ZERO_ENV, ENV):  # the same command again: a memo hit
            assert _same(model._prepare(u, C, env), _fresh(u, env))


def test_a_mutable_command_is_never_taken_from_the_memo():
    u = [400.0, 410.0, 0.01, -0.02]
    first = model._prepare(u, C, ENV)
    u[2] = -0.05  # the same list object, another command
    assert _same(model._prepare(u, C, ENV), _fresh(list(u), ENV))
    assert not _same(first, model._prepare(u, C, ENV))


def test_another_vehicle_is_never_taken_from_the_memo():
    other = model.model_constants(load_vehicle(nominal=True))
    u = ActuatorCommand(400.0, 410.0, 0.01, -0.02)
    model._prepare(u, C, ENV)
    got = model._prepare(u, other, ENV)
    o1, o2, thrust, tau, *_ = model._prepare_command(u, other)
    assert _same(got[2], thrust) and math.isfinite(got[3][0])
