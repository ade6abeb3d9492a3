"""The autopilot core: sim-link frames in, one actuator frame out per HIL_SENSOR. No I/O.

``AutopilotCore.handle(frames)`` takes the frames of one simulator step (HIL_STATE_QUATERNION,
maybe HIL_GPS, then HIL_SENSOR), runs observer + controller at the control rate on the measured
state and returns the HIL_ACTUATOR_CONTROLS frame that answers the HIL_SENSOR (time_usec echoed,
lockstep flag set). Its clock is the simulator's time_usec, so a lockstep run is deterministic;
after a simulator restart (``new_connection`` then a clock that starts over) it continues from
where it was, shifted, so that nothing downstream sees time go backwards.

Flight logic (what reference to follow, whether the motors run) is delegated to a
``FlightLogic`` object (``autopilot.commander.modes.FlightManager``); the core only turns
measurements into actuator commands and keeps the counters that the GCS surface reports.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple, Protocol

from autopilot.control.attitude import AttitudeLaw
from autopilot.control.contract import ControlLaw
from autopilot.control.controller import Controller, ControllerOutput
from autopilot.control.gains import Gains
from autopilot.navigation.origin import Origin, resolve_origin
from glmav import jit
from glmav.mav import hil, hil_fast
from glmav.mav.codec import Frame, StreamParser
from glmav.mav.units import rad_from_degE7
from glmav.params import VehicleParams
from glmav.signals import ActuatorCommand, Measurement, Reference

STOPPED = ActuatorCommand(0.0, 0.0, 0.0, 0.0)
_new = tuple.__new__
_STATE_ID, _SENSOR_ID = hil.MSG_ID_HIL_STATE_QUATERNION, hil.MSG_ID_HIL_SENSOR
_HEARTBEAT_ID = hil.MSG_ID_HEARTBEAT  # from the simulator: only its end notice means something
_sensor_time_usec = hil_fast.hil_sensor_time_usec
_encode_answer = hil_fast.encode_actuator_command


class FlightLogic(Protocol):
    """What the core asks the flight logic at every control step."""

    # gun-launched start: the launch sequence (autopilot.commander.launch) that drives the
    # actuators until its hand-over, or None
    launch: Any

    def armed(self) -> bool: ...

    def attitude_target(self) -> Any:
        """An OFFBOARD attitude / body-rate + thrust setpoint to fly instead of the position
        law (autopilot.control.attitude), or None."""
        ...

    def reference(self, meas: Measurement) -> Reference | None:
        """The reference to track now, or None when the motors must be stopped."""
        ...

    def after_control(self, meas: Measurement, out: ControllerOutput | None) -> None:
        """Hook after each step (land detection, failsafes)."""
        ...

    def on_sim_link_lost(self) -> None:
        """The sim link went silent or dropped: go to the safe state."""
        ...

    def on_sim_link_restored(self) -> None:
        """The sim link is back."""
        ...

    def on_sim_restarted(self, meas: Measurement) -> None:
        """The simulator restarted (its clock started over): a new world, first measurement."""
        ...

    def on_sim_ended(self) -> None:
        """The simulator said its scenario is over (glmav.mav.hil.is_sim_ended): not a fault,
        no failsafe follows when it closes the link."""
        ...


class LinkCounters(NamedTuple):
    sensor_msgs: int
    state_msgs: int
    rejected: int  # HIL messages dropped for NaN/inf or a bad payload
    out_of_order: int  # sensor timestamps not increasing
    rate_mismatch: int  # sensor period differs from the control period


class AutopilotCore:
    """One vehicle's control pipeline (see module doc).

    ``controller`` is any :class:`autopilot.control.contract.ControlLaw` (built by
    ``autopilot.control.registry.build``), or a paper-law preset :class:`Gains`, which builds the
    paper law at ``rate_hz`` (default: the preset's). ``rate_hz`` must be None or the law's rate
    when a ControlLaw is given.

    ``kernel="auto" | "compiled" | "reference"`` (``glmav.jit.choose``): the form of
    :meth:`handle_bytes`, the compiled receive or the Python route (the same result).

    ``home`` = (lat rad, lon rad, alt m AMSL), the local origin. With ``start_ned_m`` (the
    flight plan's start point) it is only the configured home: the first HIL_STATE_QUATERNION
    decides the origin (``autopilot.navigation.origin.resolve_origin``; ``home_given``: it came
    from ``--home`` and must agree, else HomeMismatch out of :meth:`handle`), then
    ``on_origin(origin)`` is called. Without it, ``home`` is the origin as given.
    """

    def __init__(self, vehicle: VehicleParams, controller: ControlLaw | Gains,
                 flight: FlightLogic, home, *, sysid: int = 1, compid: int = 1,
                 rate_hz: float | None = None, start_ned_m=None, home_given: bool = False,
                 on_origin: Callable[[Origin], None] | None = None, kernel: str = "auto"):
        self.vehicle = vehicle
        if isinstance(controller, Gains):
            controller = Controller(vehicle, controller, rate_hz)
        elif rate_hz is not None and float(rate_hz) != controller.rate_hz:
            raise ValueError(f"controller {controller.name!r} runs at {controller.rate_hz:g} Hz, "
                             f"not {rate_hz:g} Hz")
        self.controller: ControlLaw = controller
        self.flight = flight
        self.home = home
        self.sysid, self.compid = sysid, compid
        self.meas: Measurement | None = None
        self.cstate: Any = None  # the law's state
        self.output: ControllerOutput | None = None
        self.reference: Reference | None = None
        self.command = STOPPED
        self.last_sensor_usec: int | None = None
        self.sensor_step_us = 0  # between the last two fresh HIL_SENSOR (the simulator's step)
        self._seq = 0
        self._check_epoch = False  # set by new_connection(): does the sim clock start over?
        self._t_offset_us = 0  # added to the sim's time_usec: our clock never goes backwards
        self._n = {"sensor": 0, "state": 0, "rejected": 0, "order": 0, "rate": 0}
        self._period_us = round(1e6 / self.controller.rate_hz)
        self._attitude_law: AttitudeLaw | None = None  # built at the first attitude setpoint
        # gun-launched start: the flight logic's launch sequence (autopilot.commander.launch)
        # drives the actuators until the hand-over; it needs HIL_STATE_QUATERNION's attitude
        # quaternion and accelerations, kept as received
        self.launch = flight.launch
        self._state_wire: tuple | None = None  # its wire values (hil_fast.StateDecoder)
        self._state_payload: bytes | None = None  # or its payload, unpacked when asked for
        self._decode_state = hil_fast.StateDecoder(home)
        # handle_bytes: the compiled receive (glmav.mav.hil_kernel), or None for handle()
        self._receive = None
        if jit.choose(kernel) == "compiled":
            from glmav.mav import hil_kernel

            hil_kernel.load()
            self._receive = hil_kernel.receive
            self._rx_vals, self._rx_times = hil_kernel.receive_arrays()
            self._rx_home = None  # the home of _rx_k
            self._rx_k = (0.0, 1.0, 0.0, 0.0)
        # the origin from the first fix: (start point, home given) until it is taken
        self._origin_rule = None if start_ned_m is None else (tuple(start_ned_m), home_given)
        self.sim_ended = False  # the simulator's end notice came on this connection
        self.origin: Origin | None = None
        self._on_origin = on_origin

    @property
    def state_msg(self) -> hil.HilStateQuaternion | None:
        """The last HIL_STATE_QUATERNION, as received (built when asked for)."""
        w = self._state_wire
        if w is None and self._state_payload is not None:
            w = self._state_wire = self._decode_state(self._state_payload)[1]
        return None if w is None else hil.hil_state_from_wire(w)

    # --- counters ----------------------------------------------------------------------------
    def counters(self) -> LinkCounters:
        n = self._n
        return LinkCounters(n["sensor"], n["state"], n["rejected"], n["order"], n["rate"])

    # --- control -----------------------------------------------------------------------------
    def control(self, meas: Measurement) -> ActuatorCommand:
        """One control period on a measurement: reference from the flight logic, controller,
        allocation. Stopped motors when the flight logic says so (controller reset)."""
        launch = self.launch
        if launch is not None and launch.active:
            return self._launch_control(meas)
        if launch is not None:  # after a gun launch: the hand-over's filtered estimate
            meas = launch.estimate(meas)
        flight = self.flight
        ref = flight.reference(meas) if flight.armed() else None
        self.reference = ref
        if ref is None:
            self.cstate = None
            self.output = None
            self.command = STOPPED
            flight.after_control(meas, None)
            return STOPPED
        att = flight.attitude_target()
        if att is not None:  # OFFBOARD SET_ATTITUDE_TARGET: attitude / rates + thrust
            if self._attitude_law is None:
                self._attitude_law = AttitudeLaw(self.vehicle)
            self.cstate = None  # the law restarts from the estimate afterwards
            self.output = self._attitude_law.command(meas, att)
            self.command = self.output.command
            flight.after_control(meas, self.output)
            return self.command
        controller = self.controller
        cstate = self.cstate
        if cstate is None:
            start = meas if launch is None else launch.take_start_measurement(meas)
            self.cstate = cstate = controller.initial_state(start, ref)
        self.cstate, out = controller.update(cstate, meas, ref)
        self.output = out
        command = out.command
        if launch is not None and launch.blending(meas.t_s):  # after a gun launch's recovery
            command = launch.blend(meas, self.state_msg.attitude_quaternion, command)
        self.command = command
        flight.after_control(meas, out)
        return command

    def _launch_control(self, meas: Measurement) -> ActuatorCommand:
        """The launch sequence's command; after its hand-over the selected law starts from
        the sequence's filtered measurement (``initial_state`` at the next step, no state
        carried over) and its command is blended in (``LaunchSequence.blend``)."""
        msg = self.state_msg
        self.command = self.launch.control(meas, msg.attitude_quaternion,
                                           hil.accel_from_hil_state(msg))
        self.cstate = None
        self.output = None
        # at the hand-over the flight logic starts its hold from the filtered measurement
        self.flight.after_control(meas if self.launch.active else self.launch.estimate(meas),
                                  None)
        return self.command

    def sim_link_lost(self) -> None:
        """Failsafe entry: the flight logic takes its safe state (hold or land)."""
        self.flight.on_sim_link_lost()

    def sim_link_restored(self) -> None:
        self.flight.on_sim_link_restored()

    def new_connection(self) -> None:
        """A new sim-link connection: if its clock starts over (a restarted simulator), ours
        continues one period after the last sensor time and the flight logic is told."""
        self._check_epoch = True
        self.sim_ended = False

    def _new_epoch(self, time_usec: int) -> bool:
        self._check_epoch = False
        last = self.last_sensor_usec
        if last is None or time_usec + self._t_offset_us > last:
            return False
        self._t_offset_us = last + self._period_us - time_usec
        self.cstate = None
        return True

    def _take_origin(self, payload: bytes) -> None:
        """The first fix: the local origin (HomeMismatch when ``--home`` disagrees)."""
        msg = hil.decode_hil_state_quaternion(payload)  # HilDecodeError: not a fix
        start, given = self._origin_rule
        fix = (rad_from_degE7(msg.lat), rad_from_degE7(msg.lon), msg.alt * 1e-3)
        origin = resolve_origin(fix, start, self.home, given=given)
        self._origin_rule = None
        self.origin = origin
        self.home = origin.home
        if self._on_origin is not None:
            self._on_origin(origin)

    # --- sim link ----------------------------------------------------------------------------
    def handle(self, frames: list[Frame]) -> bytes:
        """Process sim-link frames; returns the bytes to send back (possibly empty)."""
        out = b""
        for f in frames:
            msgid = f[0]  # Frame.msgid
            if msgid == _STATE_ID:
                if self._origin_rule is not None:
                    try:
                        self._take_origin(f[4])
                    except hil.HilDecodeError:
                        self._n["rejected"] += 1
                        continue
                decode = self._decode_state
                if decode.home is not self.home:
                    decode = self._decode_state = hil_fast.StateDecoder(self.home)
                try:
                    meas, wire = decode(f[4])  # Frame.payload
                except hil.HilDecodeError:
                    self._n["rejected"] += 1
                    continue
                self._n["state"] += 1
                restarted = self._check_epoch and self._new_epoch(wire[0])
                if self._t_offset_us:
                    meas = meas._replace(t_s=(wire[0] + self._t_offset_us) * 1e-6)
                self.meas = meas
                self._state_wire, self._state_payload = wire, None
                if restarted:
                    self.flight.on_sim_restarted(meas)
            elif msgid == _SENSOR_ID:
                try:
                    time_usec = _sensor_time_usec(f[4])
                except hil.HilDecodeError:
                    self._n["rejected"] += 1
                    continue
                out += self.on_sensor(time_usec)
            elif msgid == _HEARTBEAT_ID and hil.is_sim_ended(f[4]):
                if not self.sim_ended:
                    self.sim_ended = True
                    self.flight.on_sim_ended()
        return out

    def handle_bytes(self, parser: StreamParser, data: bytes) -> tuple[int, bytes]:
        """``frames = parser.feed(data)`` and ``handle(frames)``: (the number of frames, the
        answer), the same state, counters and parser, with the scan and the decoding of
        HIL_STATE_QUATERNION and HIL_SENSOR in one compiled call
        (``glmav.mav.hil_kernel.receive``, ``StreamParser.feed_rows``) where it covers the
        step: not before the origin is taken, across a new connection's clock check or a
        restart's time offset, for a home that is not plain floats or with kernel
        'reference' (those feed and handle)."""
        if not data and not parser.buffered:  # nothing came: no frame, nothing to count
            return 0, b""
        receive = self._receive
        home = self.home
        if (receive is None or self._origin_rule is not None or self._check_epoch
                or self._t_offset_us or self._decode_state._k is None
                or self._decode_state.home is not home):
            frames = parser.feed(data)
            return len(frames), self.handle(frames)
        if home is not self._rx_home:
            lat0, lon0, alt0 = home
            self._rx_k, self._rx_home = (math.sin(lat0), math.cos(lat0), lon0, float(alt0)), home
        vals, times = self._rx_vals, self._rx_times
        rows = parser.feed_rows(data, receive, self._rx_k, vals, times)
        if rows is None:
            frames = parser.feed(data)
            return len(frames), self.handle(frames)
        out = b""
        n = self._n
        # only the rows read are converted: a state's 14 values, a sensor's flag and time
        for i, (msgid, _, _, _, a, b) in enumerate(rows):
            if msgid == _STATE_ID:
                v = vals[i].tolist()
                if v[0] == 1.0:
                    self.meas = _new(Measurement, (v[1], (v[2], v[3], v[4]), (v[5], v[6], v[7]),
                                                   (v[8], v[9], v[10]), (v[11], v[12], v[13])))
                    self._state_wire, self._state_payload = None, data[a:b]
                    n["state"] += 1
                else:  # the Python decoder: its result, or its rejection
                    out += self.handle([_new(Frame, (msgid, 0, 0, 0, data[a:b]))])
            elif msgid == _SENSOR_ID:
                if vals.item(i, 0) == 1.0:
                    out += self.on_sensor(times.item(i))
                else:
                    out += self.handle([_new(Frame, (msgid, 0, 0, 0, data[a:b]))])
            elif msgid == _HEARTBEAT_ID:
                out += self.handle([_new(Frame, (msgid, 0, 0, 0, data[a:b]))])
        return len(rows), out

    def on_sensor(self, time_usec: int) -> bytes:
        """Answer one HIL_SENSOR: exactly one HIL_ACTUATOR_CONTROLS with its time_usec."""
        n = self._n
        n["sensor"] += 1
        if self._check_epoch:
            self._new_epoch(time_usec)
        local = time_usec + self._t_offset_us
        last = self.last_sensor_usec
        if last is None or local > last:  # fresh
            if last is not None:
                step = self.sensor_step_us = local - last
                if step != self._period_us:
                    n["rate"] += 1
            meas = self.meas
            if meas is not None:
                self.last_sensor_usec = local
                self.control(meas)
        else:
            n["order"] += 1
        launch = self.launch
        seq = self._seq  # the frame's sequence number, wrapping at 256
        self._seq = (seq + 1) & 0xFF
        return _encode_answer(time_usec, self.command, self.vehicle, self.flight.armed(),
                              launch is not None and launch.deploy, seq, self.sysid,
                              self.compid)
