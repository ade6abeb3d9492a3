"""Mission CSV files: the reader (:func:`parse_csv`) and the CSV table reader the offboard
setpoint files share (:func:`read_csv_table`). There is no CSV writer: a vehicle's mission is
downloaded as a ``.plan`` or ``.waypoints`` file, which can hold every item it flies.

CSV with a header line; blank lines and lines starting with ``#`` are ignored. Columns (any
order; unknown columns are errors):

===================== ======== ==================================================================
``x_m,y_m,z_m``       one set  LOCAL_NED position (m, NED: z down, origin = home)
``lat_deg,lon_deg,``  required GLOBAL_RELATIVE_ALT position (deg; ``alt_m`` above home, up)
``alt_m``
``command``           optional ``WAYPOINT`` (default), ``TAKEOFF``, ``LAND`` (``NAV_`` prefix ok)
``yaw_deg``           optional heading; empty or ``nan`` = unchanged (MAVLink param4 NaN)
``hold_s``            optional hold time at a waypoint, default 0
``acceptance_radius_m`` opt.   waypoint acceptance radius, default 0 = the autopilot's default
``seq``               optional checked only: unique and increasing; items are numbered 0..N-1
===================== ======== ==================================================================

The same columns as a YAML list of mappings: :mod:`gcs_tools.plans.yaml_missions`
(``.yaml``/``.yml``).

There is no time column: timed references are the reference generator's business, not a
mission's (a mission says where, ``hold_s`` says how long).
"""

from __future__ import annotations

import csv
from pathlib import Path

from gcs_tools.plans.table import CSV_COLUMNS, PlanError, items_from_table
from glmav.mission import MissionItem


def read_csv_table(file: Path, columns) -> tuple[int, list[str], list[tuple[int, dict]]]:
    """A CSV file with a header as (header line, header, [(line, {column: text})]): blank lines
    and ``#`` comments skipped; an empty file, a column not in ``columns``, a duplicate column
    or a row of the wrong width is a PlanError."""
    rows = [(k + 1, line) for k, line in enumerate(file.read_text().splitlines())
            if line.strip() and not line.lstrip().startswith("#")]
    if not rows:
        raise PlanError(file, 1, "header", "empty file")
    hline, htext = rows[0]
    header = [h.strip() for h in next(csv.reader([htext]))]
    if len(set(header)) != len(header):
        raise PlanError(file, hline, "header", "duplicate column")
    for h in header:
        if h not in columns:
            raise PlanError(file, hline, h or "header", f"unknown column (known: "
                                                        f"{', '.join(columns)})")
    table = []
    for line, text in rows[1:]:
        cells = next(csv.reader([text]))
        if len(cells) != len(header):
            raise PlanError(file, line, "row", f"expected {len(header)} fields, got {len(cells)}")
        table.append((line, dict(zip(header, cells, strict=True))))
    return hline, header, table


def parse_csv(path) -> list[MissionItem]:
    """Items of a mission CSV file, validated (columns in the module doc)."""
    file = Path(path)
    return items_from_table(file, *read_csv_table(file, CSV_COLUMNS))
