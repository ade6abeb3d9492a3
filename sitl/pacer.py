"""Pacing simulated time to a multiple of wall time (``glmav-sitl --speed``).

A paced simulator that slept after every 1 ms step to stay exactly on the wall clock woke once
a step, on caches the other processes had left cold, and so did its autopilot: at real time a
vehicle's two processes cost ~1.3x the CPU of the same steps run back to back, which is what
limits the fleets one machine holds at real time. :class:`Pacer` lets simulated time lead the
wall clock by up to ``lead_s`` (4 ms by default: four steps at 1 kHz) and then sleeps until it
leads by nothing, so the steps come in short bursts, one sleep a burst. Simulated time never
leads by more than ``lead_s``, and a simulator that falls behind (a loaded machine) never sleeps
and catches up at full speed, as before. ``lead_s = 0`` sleeps before any step that would lead.

The clock and the sleep are passed in (``time.perf_counter`` and ``time.sleep`` by default) so
that the rule is tested on a simulated clock.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

#: the default lead (s): four 1 kHz steps a burst; a ground station's 50 Hz streams (20 ms)
#: never see it
PACE_LEAD_S = 0.004


class Pacer:
    """Paces simulated time to ``speed`` x wall time (speed 0: as fast as possible), letting it
    lead by up to ``lead_s`` wall seconds (module doc)."""

    def __init__(self, speed: float, lead_s: float = PACE_LEAD_S, *,
                 clock: Callable[[], float] = time.perf_counter,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        if not speed >= 0.0:
            raise ValueError(f"speed: must be >= 0, got {speed}")
        if not lead_s >= 0.0:
            raise ValueError(f"lead: must be >= 0 s, got {lead_s}")
        self.speed, self.lead_s = speed, lead_s
        self._clock, self._sleep = clock, sleep
        self.reset(0.0)

    @property
    def on_perf_counter(self) -> bool:
        """The clock is ``time.perf_counter`` (CLOCK_MONOTONIC: what a compiled loop that
        checks this pacer's rule reads, ``glmav.mav.socket_kernel.now_s``)."""
        return self._clock is time.perf_counter

    def reset(self, t_sim: float) -> None:
        """Take ``t_sim`` as now (after a stall or a wait: no catching up on it)."""
        self.t0_sim, self.t0_wall = t_sim, self._clock()

    def ahead(self, t_sim: float, speed: float | None = None) -> float:
        """How far (wall s) ``t_sim`` leads the wall clock at ``speed`` (negative: behind;
        -inf unpaced, speed 0)."""
        s = self.speed if speed is None else speed
        if s <= 0.0:
            return -math.inf
        return (t_sim - self.t0_sim) / s - (self._clock() - self.t0_wall)

    def wait(self, t_sim: float, speed: float | None = None) -> None:
        """Before the step that ends at ``t_sim``: sleep until the wall clock reaches it when it
        leads by more than ``lead_s`` (``speed`` overrides the pacer's own, as the freewheeling
        wait at real time does)."""
        ahead = self.ahead(t_sim, speed)  # -inf unpaced: never sleeps
        if ahead > self.lead_s:
            self._sleep(ahead)
