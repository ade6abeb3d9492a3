"""AutopilotCore across a simulator restart: the sim clock starts over, the autopilot's does
not (offset), so every step is still controlled and the flight logic hears of the new world."""

from __future__ import annotations

from autopilot.commander.modes import Mode
from autopilot.control.gains import load_gains
from autopilot.navigation.flight_plan import load_flight_plan
from experiments.closed_loop import make_cores
from glmav.mav import hil
from glmav.mav.codec import StreamParser
from glmav.params import load_vehicle
from sitl.runtime import SimCore
from sitl.scenario import load_scenario
from sitl.wire import SimWire


def _run(sim, ap, steps):
    to_ap, to_sim = StreamParser(), StreamParser()
    wire = SimWire(sim.vehicle, sim.home)
    answered = 0
    for _ in range(steps):
        for f in to_sim.feed(ap.handle(to_ap.feed(wire.sensor_frames(sim.sensors())))):
            if f.msgid == hil.MSG_ID_HIL_ACTUATOR_CONTROLS:
                c = hil.decode_hil_actuator_controls(f.payload)
                assert c.time_usec == round(sim.t_s * 1e6)  # the sim's own time is echoed
                sim.u = wire.actuator_command([f])
                answered += 1
        sim.step()
    return answered


def test_restarted_simulator_keeps_the_autopilot_clock_monotonic():
    scenario = load_scenario("hover")
    gains = load_gains("robust")
    sim, ap = make_cores(scenario, load_flight_plan("hover"), gains, load_vehicle(),
                         load_vehicle(nominal=True))
    assert _run(sim, ap, 300) == 300
    t_before = ap.meas.t_s
    fm = ap.flight
    assert fm.mode == Mode.TRAJECTORY and fm.armed()
    fm.pop_events()
    ap.new_connection()
    sim2 = SimCore(scenario, load_vehicle(), dt_s=0.001)  # a new run: time_usec from 0 again
    assert _run(sim2, ap, 300) == 300
    c = ap.counters()
    assert (c.out_of_order, c.rate_mismatch) == (0, 0)
    last_raw = sim2.t_s - 0.001  # the last measurement's sim time in the new run
    assert abs(ap.meas.t_s - (t_before + 0.001 + last_raw)) < 1e-9  # one period on
    texts = [e.text for e in fm.pop_events()]
    assert texts[0] == "Sim restarted" and fm.mode == Mode.LAND  # in the air: land
    assert ap.output is not None and not ap.output.singular  # controlled from the new state
    # the same connection going backwards is still out of order (no silent re-epoch)
    ap.on_sensor(1000)
    assert ap.counters().out_of_order == 1
