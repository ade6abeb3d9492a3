"""Which reader for which file: a MAVLink tlog, a PX4 ULog, or a clear one-line refusal.

By content, not by name: the ULog magic (``ULog\\x01\\x12\\x35``) ->
:mod:`gcs_tools.logs.ulog_read`; the DataFlash record header (``0xA3 0x95``, ArduPilot's
on-board ``.bin``) -> refused, not supported yet; anything else -> :mod:`gcs_tools.logs.mavlog`,
which resynchronises past damage and refuses a file without vehicle telemetry. An empty file
is refused.
"""

from __future__ import annotations

from pathlib import Path

from gcs_tools.logs.flightlog import FlightLog
from gcs_tools.logs.mavlog import LogFormatError, read_mavlink_log
from gcs_tools.logs.tlog import TlogReport
from gcs_tools.logs.ulog_write import MAGIC as ULOG_MAGIC

DATAFLASH_MAGIC = b"\xa3\x95"


def log_kind(path: str | Path) -> str:
    """``"ulog"``, ``"dataflash"``, ``"empty"`` or ``"tlog"`` (module doc)."""
    with open(path, "rb") as f:
        head = f.read(8)
    if not head:
        return "empty"
    if head.startswith(ULOG_MAGIC):
        return "ulog"
    if head.startswith(DATAFLASH_MAGIC):
        return "dataflash"
    return "tlog"


def read_log(path: str | Path) -> tuple[list[FlightLog], TlogReport]:
    """Every vehicle's FlightLog in ``path`` and the reader's report (for a ULog: its size and
    sample count). LogFormatError with a one-line reason if nothing can be reviewed."""
    p = Path(path)
    if not p.is_file():
        raise LogFormatError(f"{p}: no such log file")
    kind = log_kind(p)
    if kind == "empty":
        raise LogFormatError(f"{p}: empty log file (0 bytes)")
    if kind == "dataflash":
        raise LogFormatError(f"{p}: an ArduPilot DataFlash (.bin) log, not supported yet; review "
                             "the telemetry log (.tlog) of the flight instead")
    if kind == "ulog":
        from gcs_tools.logs.ulog_read import read_ulog

        logs = read_ulog(p)
        report = TlogReport(path=str(p), bytes_total=p.stat().st_size,
                            records=sum(len(t) for g in logs for t in g.tracks.values()))
        return logs, report
    if p.suffix.lower() == ".ulg":
        raise LogFormatError(f"{p}: named .ulg but not a ULog (no ULog magic)")
    return read_mavlink_log(p)
