"""Shared helpers for the GCS-surface tests (no tests here): a surface, a pymavlink 'user
script' link, and a fake measurement that follows the reference (perfect tracking)."""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.commander.config import FlightConfig
from autopilot.commander.modes import FlightManager
from autopilot.control.gains import load_gains
from autopilot.mavlink.param_store import ParamStore
from autopilot.mavlink.params import ParamSet
from autopilot.mavlink.surface import GcsSurface
from autopilot.mavlink.telemetry import Snapshot
from glmav.params import load_vehicle
from glmav.signals import ActuatorCommand, Measurement

M = mavlink2
HOME = (math.radians(47.397742), math.radians(8.545594), 488.0)
GCS_SYS, GCS_COMP = 255, 190


def meas(t, p=(0.0, 0.0, 0.0), v=(0.0, 0.0, 0.0), yaw=0.0) -> Measurement:
    return Measurement(float(t), tuple(p), tuple(v), (0.0, 0.0, float(yaw)), (0.0, 0.0, 0.0))


def make(config=None, store_path=None, signing=None, trajectory=None, airborne=False,
         on_change=None):
    fm = FlightManager(config or FlightConfig(), trajectory=trajectory, airborne_start=airborne)
    store = ParamStore(store_path) if store_path is not None else None
    params = ParamSet(load_gains("robust"), fm.config, load_vehicle(nominal=True), store=store,
                      on_change=on_change)
    return GcsSurface(fm, params, HOME, sysid=1, compid=1, signing=signing), fm


class Link:
    """A user script's side: encodes like pymavlink, decodes the surface's answers."""

    def __init__(self, sysid=GCS_SYS, compid=GCS_COMP, key=None):
        self.mav = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.timestamp = 1
        self.parser = M.MAVLink(None)

    def wire(self, msg):
        """The message as the vehicle receives it: packed, then parsed from bytes."""
        return self.parser.decode(bytearray(msg.pack(self.mav)))

    def send(self, surface, msg, t=0.0):
        return self.decode(surface.handle(self.wire(msg), t, "gcs"))

    @staticmethod
    def decode(frames):
        p = M.MAVLink(None)
        out = []
        for f in frames:
            out.extend(p.parse_buffer(f) or [])
        return out


def of_type(msgs, kind):
    return [m for m in msgs if m.get_type() == kind]


def command(link, surface, cmd, *params, t=0.0, target=(1, 1)):
    p = list(params) + [0.0] * (7 - len(params))
    msgs = link.send(surface, M.MAVLink_command_long_message(*target, cmd, 0, *p), t)
    acks = of_type(msgs, "COMMAND_ACK")
    return (acks[0].result if acks else None), msgs


def step(fm, m):
    """One control step of the FlightLogic contract; returns the reference."""
    ref = fm.reference(m) if fm.armed() else None
    fm.after_control(m, None)
    return ref


def fly(fm, t0, t1, dt=0.02, p0=(0.0, 0.0, 0.0), surface=None, link=None):
    """Perfect tracking from t0 to t1: the measurement is the last reference's p and v.
    Returns (t, p, refs, telemetry messages decoded)."""
    p, v = tuple(p0), (0.0, 0.0, 0.0)
    refs, msgs = [], []
    n = int(round((t1 - t0) / dt))
    t = t0
    for k in range(n + 1):
        t = t0 + k * dt
        m = meas(t, p, v)
        ref = step(fm, m)
        refs.append(ref)
        if ref is not None:
            p, v = ref.p[0], ref.p[1]
        else:
            v = (0.0, 0.0, 0.0)
        if surface is not None:
            snap = Snapshot(t, m, ref, None, ActuatorCommand(0.0, 0.0, 0.0, 0.0), fm.armed(),
                            fm.mode, int(fm.landed))
            msgs.extend(Link.decode(surface.tick(t, snap)))
    return t, p, refs, msgs
