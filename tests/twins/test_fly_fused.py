"""The in-process loop with frames on the simulator's fused step (``experiments.closed_loop.fly``
with ``wire=True, fused=True``: ``sitl.lockstep.FusedStep`` for the common step) against its
Python route (``fused=False``: ``SimWire.answer`` -> ``SimCore.step`` -> ``SimWire.step_frames``),
bit for bit.

Each test flies the same flight both ways from fresh cores and compares the whole FlightRecords
(every array exactly, the events, the launch times; all but ``wall_s``), the simulator core after
the flight (state, command, step, ground contact, deployment, the noise streams' next draws) and
the autopilot after it (its answer to the same next frames). The flights: scenarios 1-3 (no
loads, Eq. 47's sine loads, measurement noise; the 10 Hz GPS steps, whose frames the Python route
writes), a constant load and wind, a takeoff from the ground, a hold and a landing commanded from
``progress`` (the steps the kernel declines: resting, lift-off, touchdown; ``progress`` sees the
core as the Python route leaves it), a ``stop`` callback ending a flight early, and the worlds the
kernel does not take (the launch world, scenario 4's Kaimal wind), which fly the Python route
both ways, and a flight whose autopilot raises in the middle. A counting FusedStep checks that
the fused flights did take fused steps (and declined where they must) and that the others built
none."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from autopilot.control.gains import load_gains
from autopilot.navigation.flight_plan import load_flight_plan
from autopilot.vehicle import load_nominal_vehicle
from experiments import closed_loop
from experiments.closed_loop import fly, make_cores
from glmav.mav.codec import StreamParser
from sitl.lockstep import FusedStep
from sitl.scenario import LoadsConfig, WindConfig, load_scenario
from sitl.vehicle import load_true_vehicle
from sitl.wire import SimWire


class CountingFusedStep(FusedStep):
    """FusedStep counting the steps it took and the ones it declined (all instances)."""

    built = taken = declined = 0

    def __init__(self, core, wire):
        super().__init__(core, wire)
        CountingFusedStep.built += 1

    def advance(self, data):
        frames = super().advance(data)
        if frames is None:
            CountingFusedStep.declined += 1
        else:
            CountingFusedStep.taken += 1
        return frames


@pytest.fixture
def counted(monkeypatch):
    monkeypatch.setattr(closed_loop, "FusedStep", CountingFusedStep)
    CountingFusedStep.built = CountingFusedStep.taken = CountingFusedStep.declined = 0
    return CountingFusedStep


def _cores(name: str, **world):
    sc = dataclasses.replace(load_scenario(name), **world)
    return make_cores(sc, load_flight_plan(name), load_gains("robust"), load_true_vehicle(),
                      load_nominal_vehicle())


def _flight(name: str, seconds: float, fused: bool, *, world=None, stop=None, commands=None):
    """(record, sim, ap, what progress saw) of ``seconds`` of ``name`` over the wire.
    ``commands(t, flight)``: called from progress, to command the flight logic."""
    sim, ap = _cores(name, **(world or {}))
    seen = []

    def progress(t, duration_s):
        seen.append((t, sim.t_s, sim.x, tuple(sim.u), sim.k, sim.on_ground))
        if commands is not None:
            commands(t, ap.flight)

    rec = fly(sim, ap, seconds, wire=True, fused=fused, stop=stop,
              progress=progress if commands is not None else None)
    return rec, sim, ap, seen


def _assert_same_flight(a, b) -> None:
    rec_a, sim_a, ap_a, seen_a = a
    rec_b, sim_b, ap_b, seen_b = b
    for f in dataclasses.fields(rec_a):
        if f.name == "wall_s":
            continue
        va, vb = getattr(rec_a, f.name), getattr(rec_b, f.name)
        if f.name == "events":
            assert va == vb
        else:
            np.testing.assert_array_equal(va, vb, err_msg=f.name, strict=True)
    assert repr(seen_a) == repr(seen_b)
    assert repr((sim_a.x, tuple(sim_a.u), sim_a.k, sim_a.on_ground, sim_a.deploy)) == repr(
        (sim_b.x, tuple(sim_b.u), sim_b.k, sim_b.on_ground, sim_b.deploy))
    # the noise streams where the flight left them, and the autopilot's state: its answer to
    # the next step's frames (a fresh wire: the same bytes for both)
    frames = [SimWire(s.vehicle, s.home).step_frames(s) for s in (sim_a, sim_b)]
    assert frames[0] == frames[1]
    replies = [ap.handle_bytes(StreamParser(), f)[1] for ap, f in ((ap_a, frames[0]),
                                                                   (ap_b, frames[1]))]
    assert replies[0] == replies[1] and replies[0]
    assert sim_a.rng_meas.take(5) == sim_b.rng_meas.take(5)
    assert sim_a.rng_sensors.take(5) == sim_b.rng_sensors.take(5)


@pytest.mark.parametrize("name,world", [
    ("scenario1", {}), ("scenario2", {}), ("scenario3", {}),
    ("hover", {"loads": LoadsConfig("constant", force_ned_N=(0.05, -0.02, 0.1),
                                    moment_frd_Nm=(0.001, 0.0, -0.002)),
               "wind": WindConfig("constant", speed_m_s=4.0, direction_rad=0.7, up_m_s=0.3)}),
], ids=["scenario1", "scenario2", "scenario3", "constant loads and wind"])
def test_a_flight_is_the_python_route_bit_for_bit(counted, name, world):
    seconds = 4.05  # the last step not a GPS step: its frames are the fused step's
    ref = _flight(name, seconds, False, world=world)
    assert counted.built == 0
    got = _flight(name, seconds, True, world=world)
    _assert_same_flight(ref, got)
    n = int(round(seconds * 1000))
    assert counted.built == 1 and counted.declined == 0
    assert counted.taken >= 0.99 * n  # the GPS steps too (their frames by the Python route)
    assert len(got[0].t) == n + 1


def test_takeoff_hold_and_landing_from_the_ground(counted):
    """The ground world: resting, armed and a takeoff to 3 m at 1 s, a landing from 8 s, on
    the ground again (disarmed) before the end: the resting steps before the lift-off and after
    the touchdown take the Python route, the flight between the fused step; ``progress`` (20
    times) commands and reads the core."""

    def commands(t, fm):
        if 1.0 <= t < 1.5:
            assert fm.arm(t).ok and fm.takeoff(t, 3.0).ok
        if 8.0 <= t < 8.5:
            assert fm.land(t).ok

    ref = _flight("ground", 20.0, False, commands=commands)
    got = _flight("ground", 20.0, True, commands=commands)
    _assert_same_flight(ref, got)
    rec = got[0]
    z = rec.p[:, 2]
    assert z[0] == 0.0 and z.min() < -2.9 and z[-1] == 0.0  # up to 3 m and back down
    assert [text for _, text in rec.events][-2:] == ["Landing detected", "Disarmed: landed"]
    assert got[1].on_ground
    assert counted.built == 1 and counted.declined >= 1
    assert 5000 <= counted.taken < len(rec.t)


def test_a_stop_callback_ends_the_flight_where_the_python_route_does(counted):
    """``stop`` sees the core after every row: such a flight takes the Python route whole."""

    def stop(sim, ap):
        return sim.t_s >= 1.5 and sim.x[2] < 0.0

    ref = _flight("scenario2", 4.0, False, stop=stop)
    got = _flight("scenario2", 4.0, True, stop=stop)
    _assert_same_flight(ref, got)
    assert got[0].t[-1] == pytest.approx(1.5) and got[1].k == 1500
    assert counted.built == 0


def test_a_flight_that_raises_leaves_the_cores_where_the_python_route_does(counted):
    """The autopilot raises in the middle of the fused steps: the core is written back."""

    def flight(fused):
        sim, ap = _cores("scenario2")
        handle, calls = ap.handle_bytes, []

        def raising(parser, data):
            calls.append(None)
            if len(calls) == 2346:
                raise RuntimeError("the autopilot failed")
            return handle(parser, data)

        ap.handle_bytes = raising
        with pytest.raises(RuntimeError, match="the autopilot failed"):
            fly(sim, ap, 4.0, wire=True, fused=fused)
        return sim

    sim_a, sim_b = flight(False), flight(True)
    assert counted.taken >= 2300
    assert sim_b.k == 2345
    assert repr((sim_a.x, tuple(sim_a.u), sim_a.k, sim_a.on_ground)) == repr(
        (sim_b.x, tuple(sim_b.u), sim_b.k, sim_b.on_ground))
    assert sim_a.rng_meas.take(5) == sim_b.rng_meas.take(5)
    assert sim_a.rng_sensors.take(5) == sim_b.rng_sensors.take(5)


@pytest.mark.parametrize("name,seconds", [("launch", 7.0), ("scenario4", 3.0)])
def test_worlds_the_kernel_does_not_take_fly_the_python_route(counted, name, seconds):
    """The launch world (sitl.launch_sim's phases: the tube, the climb, the deployment at
    apogee, flying) and a Kaimal wind (scenario 4)."""
    ref = _flight(name, seconds, False)
    got = _flight(name, seconds, True)
    _assert_same_flight(ref, got)
    assert counted.built == 0
    if name == "launch":
        assert set(got[0].phase) == {0, 1, 2, 3} and got[1].deploy
