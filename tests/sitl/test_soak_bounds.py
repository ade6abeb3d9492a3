"""State that stays bounded over long runs and many clients: the streamed truth log,
the latency histogram, the UDP telemetry peer table."""

from __future__ import annotations

import numpy as np
import pytest

from glmav.histogram import LogHistogram
from glmav.mav.links import PeerTable, UdpLink
from sitl.runtime import SimCore
from sitl.scenario import load_scenario
from sitl.truth import TRUTH_DTYPE, TruthWriter, read_truth
from sitl.vehicle import load_true_vehicle

# --- truth stream ------------------------------------------------------------------------------


def _simulate(writer: TruthWriter | None, steps: int) -> np.ndarray:
    """``steps`` steps of the circle scenario with a varying command; the rows kept in memory
    (the reference) and, when given, streamed to ``writer``."""
    core = SimCore(load_scenario("circle"), load_true_vehicle())
    ref = np.zeros(steps, dtype=TRUTH_DTYPE)
    hover = core.u
    for k in range(steps):
        core.u = hover._replace(delta_cx_rad=0.02 * np.sin(k * 1e-2))
        ref[k] = (core.t_s, core.x, core.u, float(core.on_ground), float(core.phase))
        if writer is not None:
            writer.append(core.t_s, core.x, core.u, core.on_ground)
            assert len(writer._rows) < writer.chunk_rows  # never more than one chunk in memory
        core.step()
    return ref


def test_truth_stream_reads_back_equal_to_what_was_simulated(tmp_path):
    path = tmp_path / "truth.npy"
    w = TruthWriter(path, chunk_rows=700).open()
    ref = _simulate(w, 2500)  # 3 full chunks and a partial one
    w.close()
    got = read_truth(path)
    assert got.dtype == TRUTH_DTYPE and got.shape == (2500,)
    for name in TRUTH_DTYPE.names:
        np.testing.assert_array_equal(got[name], ref[name])  # bit for bit
    np.testing.assert_array_equal(np.load(path)["x"], ref["x"])  # plain numpy reads it too
    assert np.ptp(got["u"][:, 2]) > 0.03  # the rows differ: the command really varied


def test_truth_stream_is_readable_after_each_chunk_without_close(tmp_path):
    """A killed simulator leaves every complete chunk readable (the header counts them)."""
    path = tmp_path / "truth.npy"
    w = TruthWriter(path, chunk_rows=500).open()
    ref = _simulate(w, 1250)
    got = read_truth(path, mmap=False)  # not closed: the last 250 rows are still in memory
    assert got.shape == (1000,)
    np.testing.assert_array_equal(got["x"], ref["x"][:1000])
    w.close()
    assert read_truth(path).shape == (1250,)


def test_truth_log_must_be_npy_and_other_files_are_refused(tmp_path):
    with pytest.raises(ValueError, match=r"\.npy"):
        TruthWriter(tmp_path / "truth.npz")
    other = tmp_path / "other.npy"
    np.save(other, np.zeros((3, 21)))
    with pytest.raises(ValueError, match="not a truth log"):
        read_truth(other)


# --- latency histogram ---------------------------------------------------------------------------


@pytest.mark.parametrize("q", [0.01, 0.5, 0.9, 0.99, 0.999])
def test_histogram_quantiles_match_numpy_within_half_a_bin(q):
    """Lognormal latencies (median 100 us, a tail to ~ms) plus a few 5 ms outliers: every
    quantile within the stated relative bound 10^(1/(2 b)) - 1 (1.16 % at 100 bins a decade)."""
    rng = np.random.default_rng(18)
    x = np.concatenate([rng.lognormal(np.log(100e-6), 0.6, 200_000), np.full(300, 5e-3)])
    h = LogHistogram(1e-6, 10.0, bins_per_decade=100)
    for v in x:
        h.add(float(v))
    assert h.rel_tol == pytest.approx(10 ** 0.005 - 1)
    np.testing.assert_allclose(h.quantile(q), np.quantile(x, q), rtol=h.rel_tol * (1 + 1e-9))
    assert h.count == x.size and len(h.counts) == 700  # 7 decades: fixed size
    np.testing.assert_allclose(h.mean(), x.mean(), rtol=1e-12)


def test_histogram_known_answers_and_range_clipping():
    h = LogHistogram(1e-6, 1e-2, bins_per_decade=50)
    assert np.isnan(h.quantile(0.5))
    for k in range(1, 1001):  # 1 .. 1000 us: median 500.5 us, p99 990.01 us
        h.add(k * 1e-6)
    np.testing.assert_allclose(h.quantile(0.5), 500.5e-6, rtol=h.rel_tol)
    np.testing.assert_allclose(h.quantile(0.99), 990.01e-6, rtol=h.rel_tol)
    assert h.quantile(0.0) == 1e-6 and h.quantile(1.0) == 1000e-6  # exact min and max
    h.add(1.0)  # above the range: counted in the last bin, max kept exactly
    assert h.quantile(1.0) == 1.0 and h.count == 1001
    with pytest.raises(ValueError):
        h.quantile(1.5)


def test_histogram_add_many_is_add_of_each():
    """A block at a time (the simulator's per-step latencies): the same bins, count, minimum
    and maximum as one add() per sample, the sum to rounding; edge cases as add() takes them
    (<= 0 and NaN in the first bin, outside the range clipped to the end bins)."""
    rng = np.random.default_rng(26)
    x = np.concatenate([rng.lognormal(np.log(100e-6), 1.5, 50_000),
                        [0.0, -1e-3, np.nan, 1e-9, 10.0, 50.0, 1e-6]])
    rng.shuffle(x)
    one, block = LogHistogram(1e-6, 10.0), LogHistogram(1e-6, 10.0)
    for v in x:
        one.add(float(v))
    for chunk in np.array_split(x, 37):
        block.add_many(chunk.tolist())
    block.add_many([])
    assert block.counts == one.counts and block.count == one.count == x.size
    assert (block.min, block.max) == (one.min, one.max) == (-1e-3, 50.0)
    assert np.isnan(block.total) and np.isnan(one.total)  # the NaN sample, in both
    real = x[~np.isnan(x)]
    a, b = LogHistogram(1e-6, 10.0), LogHistogram(1e-6, 10.0)
    a.add_many(real)
    for v in real:
        b.add(float(v))
    np.testing.assert_allclose(a.total, b.total, rtol=1e-12)
    assert a.quantile(0.5) == b.quantile(0.5) and a.quantile(0.99) == b.quantile(0.99)


# --- UDP telemetry peers -------------------------------------------------------------------------


class FakeClock:
    def __init__(self, t: float = 0.0):
        self.t = t

    def __call__(self) -> float:
        return self.t


def _addr(i: int) -> tuple[str, int]:
    return (f"10.{i // 250 % 250}.{i % 250}.1", 20000 + i % 40000)


def test_peer_table_after_10000_senders_is_bounded_and_expires():
    clock = FakeClock()
    table = PeerTable(timeout_s=10.0, max_peers=4, clock=clock)
    for i in range(10_000):
        clock.t = i * 1e-3
        table.heard(_addr(i))
        assert len(table) <= 4
    assert table.active() == [_addr(i) for i in range(9996, 10_000)]  # the latest senders
    assert table.evicted == 9996
    table.heard(_addr(9997))  # heard again: now the newest, nothing evicted
    assert table.active()[-1] == _addr(9997) and table.evicted == 9996
    clock.t = 9.996 + 10.0 - 1e-6  # just before the oldest one (heard at 9.996) times out
    assert table.active() == [_addr(9996), _addr(9998), _addr(9999), _addr(9997)]
    clock.t = 9.998 + 10.0 + 1e-6  # 9996 (heard 9.996) and 9998 (9.998) have been silent 10 s
    assert table.active() == [_addr(9999), _addr(9997)]
    clock.t = 30.0
    assert table.active() == [] and table.expired == 4


def test_udp_telemetry_goes_to_live_peers_then_back_to_the_default_remote():
    import socket

    clock = FakeClock()
    rx_default, rx_peer = socket.socket(type=socket.SOCK_DGRAM), socket.socket(
        type=socket.SOCK_DGRAM)
    for s in (rx_default, rx_peer):
        s.bind(("127.0.0.1", 0))
        s.settimeout(2.0)
    link = UdpLink("127.0.0.1", 0, rx_default.getsockname(),
                   peers=PeerTable(timeout_s=10.0, clock=clock)).open()
    try:
        rx_peer.sendto(b"hello", ("127.0.0.1", link.bind_port))
        rx_peer.settimeout(2.0)
        got = []
        while not got:
            got = link.recv()
        assert got[0][1] == rx_peer.getsockname()
        link.send(b"tele-1")
        assert rx_peer.recv(100) == b"tele-1"
        clock.t = 10.5  # the peer went quiet: telemetry goes to the default remote again
        link.send(b"tele-2")
        assert rx_default.recv(100) == b"tele-2"
    finally:
        link.close()
        rx_default.close()
        rx_peer.close()


class _FakeDatagrams:
    """A UDP link's surface for UdpPort (recv/send_to/peers), fed with prepared datagrams."""

    def __init__(self, datagrams, clock):
        self.datagrams = list(datagrams)
        self.peers = PeerTable(timeout_s=10.0, max_peers=4, clock=clock)
        self.learn_peers = True
        self.replies = 0

    def recv(self):
        out, self.datagrams = self.datagrams, []
        return out

    def send_to(self, data, addr):
        self.replies += 1


def _heartbeat(key: bytes | None = None) -> bytes:
    from pymavlink.dialects.v20 import common as M

    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = 10**12
    return M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(mav)


@pytest.mark.parametrize("signed", [False, True])
def test_autopilot_peers_after_10000_senders_are_bounded_and_signed_only(signed):
    """10 000 one-shot senders of well-formed HEARTBEATs (unsigned), then one signed sender.
    Unsigned mode: the 4 latest senders are the peers; signed mode: only the signed one. The
    surface's trusted-source set does not keep any of them."""
    from autopilot.mavlink.links import UdpPort
    from autopilot.mavlink.surface import SigningConfig
    from tests.gcs_surface import make

    key = bytes(range(32))
    surface, _ = make(signing=SigningConfig(key, timestamp0=10**12) if signed else None)
    clock = FakeClock()
    hb = _heartbeat()
    link = _FakeDatagrams([(hb, _addr(i)) for i in range(10_000)], clock)
    link.datagrams.append((_heartbeat(key), ("127.0.0.1", 5000)))
    port = UdpPort(link)
    assert link.learn_peers is False  # the port decides who is a peer
    port.poll(surface, 1.0)
    if signed:
        assert link.peers.active() == [("127.0.0.1", 5000)]
        assert surface.counters["signature_rejects"] == 10_000
    else:
        assert link.peers.active() == [_addr(9997), _addr(9998), _addr(9999),
                                       ("127.0.0.1", 5000)]
    assert len(surface.trusted_sources) == 0
    clock.t = 11.0
    assert link.peers.active() == []


# --- per-message and per-sender state elsewhere ------------------------------------------------


def test_client_logs_keep_their_tail_and_count_everything():
    from gcs_tools.vehicle.client import TailLog

    log = TailLog(keep=100)
    for k in range(10_000):
        log.append((6, f"text {k}"))
    assert len(log) == 10_000 and len(list(log)) == 100
    n0 = len(log)
    log.append((4, "new"))
    assert log[n0:] == [(4, "new")]  # what arrived since n0, as with a list
    assert log[9_998:] == [(6, "text 9998"), (6, "text 9999"), (4, "new")]
    assert log[-1] == (4, "new") and log[9_950] == (6, "text 9950")
    assert next(reversed(log)) == (4, "new")
    with pytest.raises(IndexError):
        log[5]  # long gone


def test_heartbeat_sources_keep_two_per_sysid_and_warn_once():
    from pymavlink.dialects.v20 import common as M

    from gcs_tools.logs.logger import HeartbeatSources

    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    hb = M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(mav)
    seen = HeartbeatSources()
    warnings = [w for i in range(10_000) if (w := seen.see(hb, _addr(i))) is not None]
    assert len(warnings) == 1 and "sysid 255" in warnings[0]
    assert len(seen.sources[255]) == 2


def test_tcp_send_queue_is_capped_and_keeps_whole_sends():
    """A peer that stops reading: the queue stops at max_queue_bytes, later sends are dropped
    whole, and what does arrive is a sequence of whole, in-order sends."""
    from glmav.mav.links import TcpServer, tcp_connect

    srv = TcpServer("127.0.0.1", 0).open()
    client = tcp_connect("127.0.0.1", srv.port)
    server_side = srv.accept(2.0)
    try:
        client.max_queue_bytes = 64 * 1024
        block = 1000
        for k in range(20_000):  # 20 MB, far beyond the kernel buffers and the cap
            client.send(k.to_bytes(4, "little") * (block // 4))
            assert len(client._out) <= client.max_queue_bytes
        assert client.dropped_bytes > 0 and client.dropped_bytes % block == 0
        got = bytearray()
        server_side.sock.setblocking(True)
        server_side.sock.settimeout(0.5)
        while not client.flush(0.01) or len(got) % block:
            got += server_side.sock.recv(1 << 20)
        try:
            while True:
                chunk = server_side.sock.recv(1 << 20)
                if not chunk:
                    break
                got += chunk
        except TimeoutError:
            pass
        assert len(got) % block == 0
        ids = [int.from_bytes(got[i:i + 4], "little") for i in range(0, len(got), block)]
        assert all(got[i:i + block] == got[i:i + 4] * (block // 4)
                   for i in range(0, len(got), block))  # every send whole
        assert ids == sorted(ids) and len(ids) == 20_000 - client.dropped_bytes // block
    finally:
        client.close()
        server_side.close()
        srv.close()

