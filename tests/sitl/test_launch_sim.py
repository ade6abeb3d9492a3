"""sitl.launch_sim.LaunchStep (SimCore's stepper of a [launch] scenario): in the air it is
sitl.launch's step, bit for bit; a shot that reaches the ground before it flies comes to rest
there and flies on as the ground model; its accelerometer reading follows the phase."""

from __future__ import annotations

import dataclasses

import pytest

from glmav.params import load_vehicle
from glmav.signals import ActuatorCommand
from sitl import ground, model
from sitl import launch as L
from sitl.launch_sim import LaunchStep
from sitl.model import Environment

VEHICLE = load_vehicle()
LP = dataclasses.replace(L.load_launch(), deploy_trigger="command", exit_speed_m_s=45.0,
                         elevation_deg=45.0)
U = ActuatorCommand(0.0, 0.0, 0.0, 0.0)
ENV = Environment(wind_ned=(1.0, -0.5, 0.0))
DT = L.DT_S
FAR_BELOW = 1e4  # m: a ground the shot never reaches


def test_in_the_air_it_is_the_launch_step_bit_for_bit():
    s = LaunchStep(LP, VEHICLE)
    world = L.LaunchWorld.build(LP, VEHICLE)
    assert s.phase is L.Phase.TUBE
    assert s.c == model.model_constants(world.vehicle)
    x_ref, mode, x = L.initial_state(world), L.initial_mode(), s.initial_state()
    assert x == x_ref
    phases = set()
    for k in range(5000):  # the tube, the ballistic flight, the deployment from 1.5 s
        t = k * DT
        deploy = t >= 1.5
        assert s.specific_force(t, x, U, ENV, False) == L.specific_force_frd(t, x_ref, U, world,
                                                                             mode, ENV)
        x, on_ground = s.step(t, x, U, ENV, deploy, DT, FAR_BELOW)
        x_ref, mode = L.step(t, x_ref, mode, U, world, deploy, ENV, DT)
        assert x == x_ref and s.mode == mode and not on_ground
        phases.add(mode.phase)
        if mode.phase is L.Phase.FLYING:
            break
    assert phases == set(L.Phase)  # the tube, ballistic, deploying, and the hand-over


def test_a_shot_that_lands_folded_comes_to_rest_and_then_is_the_ground_model():
    s = LaunchStep(LP, VEHICLE)
    x0 = s.initial_state()
    ground_z = x0[2] + 0.5  # half a metre below the muzzle's start
    x, t, on_ground, prev = x0, 0.0, False, x0
    for k in range(20_000):
        t = k * DT
        prev = x
        x, on_ground = s.step(t, x, U, ENV, False, DT, ground_z)
        if on_ground:
            break
    assert on_ground and s.phase is L.Phase.FLYING and t > 1.0  # it flew before it fell
    world = L.LaunchWorld.build(LP, VEHICLE)
    xn, _ = L.step(t, prev, L.LaunchMode(L.Phase.BALLISTIC), U, world, False, ENV, DT)
    assert xn[2] >= ground_z
    assert x == ground.resting_state(xn, ground_z)  # levelled at rest where it fell
    assert x[2] == ground_z and x[3:6] == (0.0, 0.0, 0.0)
    # from here on: the normal step with ground contact, and the model's accelerometer
    for k in range(1, 50):
        tk = t + k * DT
        assert s.specific_force(tk, x, U, ENV, on_ground) == model.specific_force_frd(
            x, U, s.c, ENV, on_ground)
        want = ground.step(tk, x, U, s.c, ENV, DT, ground_z)
        x, on_ground = s.step(tk, x, U, ENV, False, DT, ground_z)
        assert (x, on_ground) == (want.x, want.on_ground)
    assert on_ground and x[2] == pytest.approx(ground_z)
