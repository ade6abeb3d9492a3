"""Bad logs: a one-line error (exit 2) or a partial review that says what it read; never a half
written output folder."""

import re
from pathlib import Path

import pytest

from gcs_tools.logs import review as review_mod
from gcs_tools.logs.review import ReviewError, main, review
from gcs_tools.logs.tlog import read_tlog
from tests import review_fixtures as F

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def px4_tlog(tmp_path_factory):
    p = tmp_path_factory.mktemp("bad") / "px4.tlog"
    F.write_flight(p, "px4")
    return p


def _unknown_dialect_frames(n: int) -> bytes:
    """MAVLink 2 frames of a message id no dialect of pymavlink's ardupilotmega knows."""
    out = b""
    for k in range(n):
        payload = bytes(range(12))
        msgid = 0xABCDE
        head = bytes((0xFD, len(payload), 0, 0, k & 0xFF, 1, 1, msgid & 0xFF, (msgid >> 8) & 0xFF,
                      msgid >> 16))
        out += (1_700_000_000_000_000 + k).to_bytes(8, "big") + head + payload + b"\x00\x00"
    return out


@pytest.mark.parametrize(("name", "content", "message"), [
    ("empty.tlog", b"", "empty log file (0 bytes)"),
    ("flight.bin", b"\xa3\x95\x80\x80\x59FMT\x00" + bytes(200),
     "an ArduPilot DataFlash (.bin) log, not supported yet"),
    ("other.tlog", _unknown_dialect_frames(50),
     "50 records with message ids unknown to the ardupilotmega dialect (another dialect?)"),
    ("zeros.tlog", bytes(1000), "1000 bytes skipped"),
    ("fake.ulg", b"\xfe" * 100, "named .ulg but not a ULog"),
    ("short.ulg", b"ULog\x01\x12\x35\x01\x00", "not a readable ULog"),
])
def test_one_line_error_and_nothing_written(tmp_path, capsys, name, content, message):
    path = tmp_path / name
    path.write_bytes(content)
    out = tmp_path / "out"
    with pytest.raises(ReviewError, match=re.escape(message)):
        review(path, out)
    assert main([str(path), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == [name]


def test_truncated_tlog_is_a_partial_review(px4_tlog, tmp_path, capsys):
    data = px4_tlog.read_bytes()
    recs = read_tlog(px4_tlog)[0]
    cut = recs[len(recs) // 2].offset + 11  # inside a record
    bad = tmp_path / "cut.tlog"
    bad.write_bytes(data[:cut])
    res = review(bad, tmp_path / "o", figures=False)
    log = res.logs[1]
    assert res.report.truncated_tail_bytes == 11
    assert any("truncated tail 11 bytes" in n for n in log.notes)
    pos = log.tracks["position"]
    assert F.T_START == pos.t[0] < pos.t[-1] < F.T_END  # what was read, from the start
    html = res.html.read_text()
    assert "Corrupted log: skipped 11 bytes" in html
    assert main([str(bad), "-o", str(tmp_path / "c"), "--no-png"]) == 0
    assert "warning:" in capsys.readouterr().err


def test_truncated_ulog_is_a_partial_review(tmp_path):
    data = (DATA / "px4_sample_cut.ulg").read_bytes()
    bad = tmp_path / "half.ulg"
    bad.write_bytes(data[:len(data) * 2 // 3])
    res = review(bad, tmp_path / "o", figures=False)
    (note,) = [n for n in res.logs[1].notes if "truncated" in n]
    assert "runs past the end of the file" in note
    assert "ULog file corrupt or truncated" in res.html.read_text()


def test_a_failure_while_writing_leaves_nothing(px4_tlog, tmp_path, monkeypatch):
    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(review_mod, "render", boom)
    out = tmp_path / "out"
    with pytest.raises(OSError, match="disk full"):
        review(px4_tlog, out, write_json=True, write_csv=True)
    assert not out.exists() and list(tmp_path.iterdir()) == []
    # an existing output folder keeps what it had
    out.mkdir()
    (out / "keep.txt").write_text("x")
    with pytest.raises(OSError):
        review(px4_tlog, out, write_json=True)
    assert [p.name for p in out.iterdir()] == ["keep.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
