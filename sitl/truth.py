"""The simulator's ground-truth log: one row per step, streamed to a ``.npy`` file in chunks.

A run of days at 1 kHz cannot hold its truth in memory (176 bytes a step: 634 MB per simulated
hour), so :class:`TruthWriter` keeps at most ``chunk_rows`` rows and appends them to the file,
then rewrites the header's row count: the file is a valid ``.npy`` after every chunk, so a
killed simulator leaves everything up to its last chunk readable. Disk use still grows by
634 MB per simulated hour, which is why the truth log is off unless asked for (``--truth-log``).

The file is one structured array, ``np.load(path, mmap_mode="r")`` reads it without loading it:
``t`` (s), ``x`` (15: p NED m, v NED m/s, q wxyz, omega FRD rad/s, rotor speeds rad/s), ``u``
(4: Omega1, Omega2 rad/s, delta_cx, delta_cy rad, the command held over the step),
``on_ground`` (0/1) and ``phase`` (``sitl.launch.Phase``: 0 tube, 1 ballistic, 2 deploying,
3 flying; 3 throughout a run without a launch).
"""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np

TRUTH_DTYPE = np.dtype([("t", "<f8"), ("x", "<f8", (15,)), ("u", "<f8", (4,)),
                        ("on_ground", "<f8"), ("phase", "<f8")])
TRUTH_COLUMNS = 22  # float64 values per row, in the order of TRUTH_DTYPE
HEADER_BYTES = 256  # fixed, so the row count can be rewritten in place
_MAGIC = b"\x93NUMPY\x01\x00"


def npy_header(rows: int) -> bytes:
    """A .npy (version 1.0) header of ``rows`` truth rows, padded to HEADER_BYTES."""
    d = {"descr": np.lib.format.dtype_to_descr(TRUTH_DTYPE), "fortran_order": False,
         "shape": (rows,)}
    text = repr(d).encode("latin1")
    pad = HEADER_BYTES - len(_MAGIC) - 2 - len(text) - 1
    if pad < 0:
        raise ValueError("truth header does not fit")
    body = text + b" " * pad + b"\n"
    return _MAGIC + len(body).to_bytes(2, "little") + body


class TruthWriter:
    """Appends truth rows to ``path`` in chunks of ``chunk_rows`` (see module doc). The
    constructor opens nothing; ``open()`` creates the file."""

    def __init__(self, path: Path, chunk_rows: int = 1000):
        path = Path(path)
        if path.suffix != ".npy":
            raise ValueError(f"--truth-log: the ground truth is streamed to a .npy file, got "
                             f"{str(path)!r}")
        if chunk_rows < 1:
            raise ValueError("chunk_rows must be >= 1")
        self.path = path
        self.chunk_rows = chunk_rows
        self.rows_written = 0
        self._rows: list[tuple] = []
        self._f = None

    def open(self) -> TruthWriter:
        self._f = self.path.open("wb")
        self._f.write(npy_header(0))
        self._f.flush()
        return self

    def append(self, t_s: float, x, u, on_ground: bool, phase: int = 3) -> None:
        """One step's row: time, the 15 states, the 4 commands, on the ground, the phase."""
        self._rows.append((t_s, *x, *u, float(on_ground), float(phase)))
        if len(self._rows) >= self.chunk_rows:
            self.flush()

    def flush(self) -> None:
        """Write the rows kept so far, then the new row count."""
        f = self._f
        if f is None:
            raise ValueError("TruthWriter: open() first")
        if not self._rows:
            return
        a = np.asarray(self._rows, dtype="<f8")
        if a.shape[1] != TRUTH_COLUMNS:
            raise ValueError(f"a truth row has {TRUTH_COLUMNS} values, got {a.shape[1]}")
        f.seek(0, 2)
        f.write(a.tobytes())
        self.rows_written += a.shape[0]
        self._rows.clear()
        f.flush()  # the data before the header that counts it
        f.seek(0)
        f.write(npy_header(self.rows_written))
        f.flush()

    def close(self) -> None:
        if self._f is not None:
            self.flush()
            self._f.close()
            self._f = None


def read_truth(path: Path, *, mmap: bool = True) -> np.ndarray:
    """The truth rows of ``path`` as a structured array (memory-mapped unless ``mmap`` is
    False); ValueError when the file is not a truth log."""
    with Path(path).open("rb") as f:
        head = f.read(HEADER_BYTES)
    if head[:6] != _MAGIC[:6]:
        raise ValueError(f"{path}: not a .npy truth log")
    n = int.from_bytes(head[8:10], "little")
    d = ast.literal_eval(head[10:10 + n].decode("latin1"))
    if np.dtype(np.lib.format.descr_to_dtype(d["descr"])) != TRUTH_DTYPE:
        raise ValueError(f"{path}: not a truth log (columns {d['descr']})")
    return np.load(path, mmap_mode="r" if mmap else None)
