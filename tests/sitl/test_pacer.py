"""sitl.pacer.Pacer on a simulated wall clock: when it sleeps, for how long, and what a run of
steps looks like against the wall clock."""

from __future__ import annotations

import math

import pytest
from numpy.testing import assert_allclose

from sitl.pacer import PACE_LEAD_S, Pacer


class WallClock:
    """A wall clock that moves only when a step takes time or the pacer sleeps."""

    def __init__(self) -> None:
        self.t = 100.0
        self.sleeps: list[tuple[int, float]] = []  # (step, seconds)
        self.k = 0

    def __call__(self) -> float:
        return self.t

    def sleep(self, s: float) -> None:
        self.sleeps.append((self.k, s))
        self.t += s


def fly(pacer: Pacer, clock: WallClock, steps: int, dt: float, cost_s: float,
        speed: float | None = None) -> list[float]:
    """``steps`` steps of ``dt`` simulated s, each ``cost_s`` of wall time, paced as the server
    paces them (a wait before each step's frames go out); the lead after each wait."""
    leads = []
    for k in range(1, steps + 1):
        clock.k = k
        clock.t += cost_s
        pacer.wait(k * dt, speed)
        leads.append(pacer.ahead(k * dt, speed))
    return leads


@pytest.mark.parametrize("lead_s, burst", [(0.004, 5), (0.0, 1), (0.010, 12)])
def test_steps_come_in_bursts_and_never_lead_by_more_than_the_lead(lead_s, burst):
    """A step that costs a tenth of its 1 ms gains 0.9 ms of lead: ``burst`` steps pass the
    lead, then one sleep takes it back to nothing."""
    clock = WallClock()
    pacer = Pacer(1.0, lead_s, clock=clock, sleep=clock.sleep)
    leads = fly(pacer, clock, 1000, 0.001, 0.0001)
    assert max(leads) <= lead_s + 1e-12
    steps = [k for k, _ in clock.sleeps]
    assert steps == list(range(burst, 1001, burst))
    assert_allclose([s for _, s in clock.sleeps], 0.0009 * burst, rtol=1e-6)
    # the wall clock kept simulated time: 1 s in 1 s, but for the last burst's lead
    assert 0.0 <= 1.0 - (clock.t - 100.0) <= lead_s + 1e-9


def test_behind_it_never_sleeps_and_catches_up():
    """50 ms behind (a hiccup before the first step), 0.8 ms gained a step: not one sleep until
    the lead passes 4 ms, at step 68 (68 * 0.8 - 50 = 4.4 ms)."""
    clock = WallClock()
    pacer = Pacer(1.0, clock=clock, sleep=clock.sleep)
    assert pacer.lead_s == PACE_LEAD_S == 0.004
    clock.t += 0.050
    leads = fly(pacer, clock, 100, 0.001, 0.0002)
    assert clock.sleeps[0][0] == 68
    assert_allclose(clock.sleeps[0][1], 68 * 0.0008 - 0.050, atol=1e-12)
    assert all(a < 0.0 for a in leads[:62]) and leads[62] > 0.0  # ahead from step 63


@pytest.mark.parametrize("speed, wall", [(2.0, 0.5), (0.5, 2.0), (1.0, 1.0)])
def test_speed_scales_the_wall_time(speed, wall):
    clock = WallClock()
    pacer = Pacer(speed, 0.0, clock=clock, sleep=clock.sleep)
    fly(pacer, clock, 1000, 0.001, 0.0)
    assert_allclose(clock.t - 100.0, wall, rtol=1e-9)


def test_unpaced_never_sleeps_but_the_freewheeling_wait_paces_at_real_time():
    clock = WallClock()
    pacer = Pacer(0.0, 0.0, clock=clock, sleep=clock.sleep)
    leads = fly(pacer, clock, 1000, 0.001, 0.0)
    assert clock.sleeps == [] and clock.t == 100.0 and leads[-1] == -math.inf
    fly(pacer, clock, 10, 0.001, 0.0, speed=1.0)  # SimServer's freewheel: speed=1.0
    assert_allclose(clock.t - 100.0, 0.010, rtol=1e-9)


def test_reset_forgets_a_stall():
    clock = WallClock()
    pacer = Pacer(1.0, 0.0, clock=clock, sleep=clock.sleep)
    fly(pacer, clock, 10, 0.001, 0.0)
    clock.t += 2.0  # stalled 2 s at t_sim = 10 ms: no catching up afterwards
    pacer.reset(0.010)
    pacer.wait(0.011)
    assert clock.sleeps[-1][1] == pytest.approx(0.001)


@pytest.mark.parametrize("speed, lead", [(-1.0, 0.004), (math.nan, 0.004), (1.0, -0.001),
                                         (1.0, math.nan)])
def test_bad_arguments_are_refused(speed, lead):
    with pytest.raises(ValueError, match="speed|lead"):
        Pacer(speed, lead)


@pytest.mark.parametrize("value", ["-1", "nan"])
def test_the_simulators_flag_refuses_a_negative_lead(value, capsys):
    from sitl.server import main

    assert main(["--pace-lead-ms", value, "--speed", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--pace-lead-ms: must be >= 0" in err[0]
