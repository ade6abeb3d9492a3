"""Sim-link codec speed: glmav.mav (struct layouts + C CRC) vs pymavlink's generic path.

Prints microseconds per call (best of several repeats, so the figure is the machine's, not the
neighbours' load):

* encode: ours ``encode_*(msg, seq, sysid, compid)`` from the wire NamedTuple; pymavlink
  ``MAVLink.<msg>_encode(...).pack(mav)``.
* decode: ours ``StreamParser.feed(frame)`` + ``decode_*(payload)``; pymavlink ``parse_char``
  (whole frame at once) and ``parse_buffer``, both returning the message object.
* the autopilot's per-step paths (glmav.mav.hil_fast: StateDecoder, hil_sensor_time_usec,
  encode_actuator_command) vs their references in glmav.mav.hil (the message-tuple functions).
* GCS telemetry frames: codec.MessagePacker vs pymavlink's ``msg.pack(mav)``.
* the checksum of one frame as the hot paths compute it, with each implementation of crc16.
* CRC of 100 bytes: ours (crc.crc16: fastcrc when installed, else crc_hqx over bit-reversed
  bytes), the table loop, pymavlink's x25crc (fastcrc when installed) and x25crc_slow.

Run: ``.venv/bin/python bench/bench_codec.py [--number N]``.
"""

from __future__ import annotations

import argparse
import os
import timeit

from pymavlink.dialects.v20 import common as c
from pymavlink.generator.mavcrc import x25crc, x25crc_slow

from glmav.mav import codec, crc, hil, hil_fast
from glmav.params import load_vehicle
from glmav.signals import ActuatorCommand


def _best_us(fn, number: int, repeat: int = 5) -> float:
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def _cases():
    sensor = hil.hil_sensor_from_si(12.345, (0.1, -0.2, -9.8), (0.01, 0.02, -0.03),
                                    (0.21, 0.01, 0.42), 1001.3, 0.0, 110.2, 14.6,
                                    hil.FIELDS_ACCEL | hil.FIELDS_GYRO | hil.FIELDS_BARO)
    home = (0.8278, 0.1491, 488.0)
    gps = hil.hil_gps_from_fix(12.345, 0.82781, 0.14912, 588.1, (1.2, -0.4, 0.1), 0.8, 1.2, 3, 11)
    state = hil.hil_state_from_truth(12.345, (10.0, -5.0, -100.0), (1.2, -0.4, 0.1),
                                     (0.99, 0.01, -0.02, 0.1), (0.1, -0.2, 0.3),
                                     (0.1, 0.2, -9.8), home)
    act = hil.hil_actuator_controls(12345000, (0.5, 0.52, 0.01, -0.02), armed=True)
    return [
        ("HIL_SENSOR", sensor, hil.encode_hil_sensor, hil.decode_hil_sensor,
         lambda m, mav: mav.hil_sensor_encode(*m)),
        ("HIL_GPS", gps, hil.encode_hil_gps, hil.decode_hil_gps,
         lambda m, mav: mav.hil_gps_encode(**m._asdict())),
        ("HIL_STATE_QUATERNION", state, hil.encode_hil_state_quaternion,
         hil.decode_hil_state_quaternion,
         lambda m, mav: mav.hil_state_quaternion_encode(
             m.time_usec, list(m.attitude_quaternion), *m[2:])),
        ("HIL_ACTUATOR_CONTROLS", act, hil.encode_hil_actuator_controls,
         hil.decode_hil_actuator_controls,
         lambda m, mav: mav.hil_actuator_controls_encode(m.time_usec, list(m.controls), m.mode,
                                                         m.flags)),
    ]


def _lockstep_row(n: int) -> None:
    """One lockstep step of codec work on both sides: the simulator encodes HIL_SENSOR and
    HIL_STATE_QUATERNION and decodes HIL_ACTUATOR_CONTROLS; the autopilot the reverse."""
    (s_name, sensor, enc_s, dec_s, pm_s), _, (_, state, enc_q, dec_q, pm_q), \
        (_, act, enc_a, dec_a, pm_a) = _cases()
    sim_rx, ap_rx = codec.StreamParser(), codec.StreamParser()

    def ours():
        down = enc_s(sensor, 1, 1, 1) + enc_q(state, 2, 1, 1)
        fs = ap_rx.feed(down)
        dec_s(fs[0].payload)
        dec_q(fs[1].payload)
        (fa,) = sim_rx.feed(enc_a(act, 3, 1, 1))
        dec_a(fa.payload)

    mav_sim = c.MAVLink(None, srcSystem=1, srcComponent=1)
    mav_ap = c.MAVLink(None, srcSystem=1, srcComponent=1)

    def theirs():
        down = pm_s(sensor, mav_sim).pack(mav_sim) + pm_q(state, mav_sim).pack(mav_sim)
        mav_ap.parse_buffer(down)
        mav_sim.parse_buffer(pm_a(act, mav_ap).pack(mav_ap))

    o, t = _best_us(ours, n // 2), _best_us(theirs, n // 2)
    print(f"one lockstep step, both sides (2 encodes + 2 decodes down, 1 + 1 up): "
          f"ours {o:.1f} us, pymavlink {t:.1f} us ({t / o:.1f}x); at 1 kHz the codec takes "
          f"{o / 10:.2f} % vs {t / 10:.2f} % of real time")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--number", type=int, default=20000, help="calls per timing repeat")
    n = ap.parse_args().number

    mav = c.MAVLink(None, srcSystem=1, srcComponent=1)
    mav.seq = 5  # pack() does not advance it
    rows = []
    for name, msg, encode, decode, pm_encode in _cases():
        frame = encode(msg, 5, 1, 1)
        assert frame == pm_encode(msg, mav).pack(mav)  # the same bytes
        parser = codec.StreamParser()
        feed = parser.feed

        def ours_decode(frame=frame, feed=feed, decode=decode):
            return decode(feed(frame)[0].payload)

        rx = c.MAVLink(None)
        rows.append((
            name, len(frame),
            _best_us(lambda m=msg, e=encode: e(m, 5, 1, 1), n),
            _best_us(lambda m=msg, e=pm_encode: e(m, mav).pack(mav), n),
            _best_us(ours_decode, n),
            _best_us(lambda f=frame, rx=rx: rx.parse_char(f), n),
            _best_us(lambda f=frame, rx=rx: rx.parse_buffer(f), n),
        ))
        assert parser.counters.frames_ok > 0 and parser.counters.dropped == 0

    print(f"{'message':<22} {'bytes':>5} {'enc ours':>9} {'enc pymav':>10} {'x':>5} "
          f"{'dec ours':>9} {'parse_char':>11} {'parse_buf':>10} {'x':>5}   (us per call)")
    for name, size, eo, ep, do, dc, db in rows:
        print(f"{name:<22} {size:>5} {eo:>9.2f} {ep:>10.2f} {ep / eo:>5.1f} "
              f"{do:>9.2f} {dc:>11.2f} {db:>10.2f} {min(dc, db) / do:>5.1f}")

    print()
    _lockstep_row(n)

    print()
    _autopilot_step_rows(n)

    print()
    _telemetry_rows(n)
    print()
    _frame_crc_row(n)

    data = os.urandom(100)
    print()
    print(f"CRC-16/MCRF4XX of 100 bytes (us): ours {_best_us(lambda: crc.crc16(data), n):.2f}"
          f" (fast path: {crc.FAST_PATH}), table loop "
          f"{_best_us(lambda: crc.crc16_table(data), n // 10):.2f}, pymavlink x25crc "
          f"{_best_us(lambda: x25crc(data).crc, n):.2f}, x25crc_slow "
          f"{_best_us(lambda: x25crc_slow(data).crc, n // 10):.2f}")


def _autopilot_step_rows(n: int) -> None:
    """The autopilot's per-step sim-link paths against the routes they replaced (the same
    values and bytes; tests/twins/test_mav_fast_paths.py): HIL_STATE_QUATERNION to the Measurement,
    HIL_SENSOR's time, the actuator answer."""
    _, _, (_, state, *_), _ = _cases()
    home = (0.8278, 0.1491, 488.0)
    sp = hil.encode_hil_sensor_si(12.345, (0.1, -0.2, -9.8), (0.01, 0.02, -0.03),
                                  (0.21, 0.01, 0.42), 1001.3, 0.0, 110.2, 14.6,
                                  hil.FIELDS_ACCEL | hil.FIELDS_GYRO | hil.FIELDS_BARO)[10:-2]
    qp = hil.encode_hil_state_quaternion(state)[10:-2]
    decode_state, decode_ref = hil_fast.StateDecoder(home), hil.StateDecoder(home)
    vehicle = load_vehicle(nominal=True)
    cmd = ActuatorCommand(700.0, 690.0, 0.01, -0.02)
    rows = [
        ("state -> Measurement", lambda: decode_state(qp),
         lambda: decode_ref(qp)),
        ("HIL_SENSOR time_usec", lambda: hil_fast.hil_sensor_time_usec(sp),
         lambda: hil.hil_sensor_time_usec(sp)),
        ("actuator answer frame",
         lambda: hil_fast.encode_actuator_command(12345000, cmd, vehicle, True, False, 7, 1, 1),
         lambda: hil.encode_actuator_command(12345000, cmd, vehicle, True, False, 7, 1, 1)),
    ]
    print(f"{'autopilot per step':<28} {'now':>7} {'route':>7} {'x':>5}   (us per call; route = "
          "the message-tuple functions)")
    for name, fast, ref in rows:
        f, r = _best_us(fast, n), _best_us(ref, n)
        print(f"{name:<28} {f:>7.2f} {r:>7.2f} {r / f:>5.1f}")


def _telemetry_rows(n: int) -> None:
    """GCS telemetry frames: codec.MessagePacker (what GcsSurface.pack uses unsigned) vs
    pymavlink's msg.pack(mav), the same bytes."""
    mav = c.MAVLink(None, srcSystem=1, srcComponent=1)
    packer = codec.MessagePacker()
    msgs = [c.MAVLink_attitude_message(12345, 0.1, -0.2, 0.3, 0.01, 0.02, -0.03),
            c.MAVLink_actuator_output_status_message(12345000, 4, [700.0, 690.0, 0.01, -0.02]
                                                     + [0.0] * 28),
            c.MAVLink_named_value_float_message(12345, b"RPX", 0.25)]
    print(f"{'telemetry message':<28} {'packer':>7} {'pymav':>7} {'x':>5}   (us per frame)")
    for m in msgs:
        assert packer(m, 0, 1, 1) == m.pack(mav)
        o = _best_us(lambda m=m: packer(m, 0, 1, 1), n)
        t = _best_us(lambda m=m: m.pack(mav), n)
        print(f"{m.get_type():<28} {o:>7.2f} {t:>7.2f} {t / o:>5.1f}")


def _frame_crc_row(n: int) -> None:
    """The checksum of one 70-byte HIL frame as the hot paths compute it (crc16 of the bytes
    after the magic, then of the crc_extra byte), with each implementation crc.crc16 can be."""
    frame = bytes((codec.MAGIC_V2,)) + os.urandom(69)
    extra = crc.BYTE[137]
    impls = [("fastcrc", crc._fastcrc), ("crc_hqx", crc._crc16_hqx),
             ("table", crc.crc16_table)] if crc.FASTCRC else [("crc_hqx", crc._crc16_hqx),
                                                            ("table", crc.crc16_table)]
    want = x25crc_slow(frame[1:] + extra).crc
    cells = []
    for name, fn in impls:
        assert fn(extra, fn(frame[1:])) == want
        us = _best_us(lambda fn=fn: fn(extra, fn(frame[1:])), n if name != "table" else n // 10)
        cells.append(f"{name} {us:.2f}")
    print(f"frame checksum, 70-byte frame (us; crc16 is {crc.crc16.__name__}): "
          + ", ".join(cells))


if __name__ == "__main__":
    main()
