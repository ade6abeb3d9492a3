"""YAML missions: the CSV format of :mod:`gcs_tools.plans.csv_missions` written as YAML.

The document is a list of items, or a mapping whose only key ``items`` holds that list; each item
is a mapping of the CSV columns (``x_m, y_m, z_m`` or ``lat_deg, lon_deg, alt_m``; ``command``,
``yaw_deg``, ``hold_s``, ``acceptance_radius_m``, ``seq``) to plain values. A missing key or
``null`` is an empty cell, as in the CSV::

    items:
      - {command: TAKEOFF, x_m: 0, y_m: 0, z_m: -5}
      - {x_m: 2, y_m: 0, z_m: -5, yaw_deg: 90, hold_s: 1}
      - {command: LAND, x_m: 2, y_m: 0, z_m: 0}

Values are read as the text YAML gives and converted by the same rules as CSV cells, so the two
formats accept and refuse the same missions; errors name the YAML line.
"""

from __future__ import annotations

from pathlib import Path

import yaml

from gcs_tools.plans.table import CSV_COLUMNS, PlanError, items_from_table
from glmav.mission import MissionItem

_NULL = "tag:yaml.org,2002:null"
_SPECIAL = {".nan": "nan", ".inf": "inf", "+.inf": "inf", "-.inf": "-inf"}  # YAML's spellings


def _line(node) -> int:
    return node.start_mark.line + 1


def _item_list(file: Path, root):
    if isinstance(root, yaml.MappingNode):
        keys = [k.value for k, _ in root.value]
        if keys != ["items"]:
            raise PlanError(file, _line(root), "items", f"expected only the key 'items', got "
                                                        f"{', '.join(map(str, keys)) or 'none'}")
        root = root.value[0][1]
    if not isinstance(root, yaml.SequenceNode):
        raise PlanError(file, _line(root), "items", "expected a list of items")
    return root


def parse_yaml(path) -> list[MissionItem]:
    """Items of a YAML mission file, validated like a CSV mission (module doc)."""
    file = Path(path)
    try:
        root = yaml.compose(file.read_text(), Loader=yaml.SafeLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or "not YAML"
        raise PlanError(file, mark.line + 1 if mark else 1, "yaml", problem) from None
    if root is None:
        raise PlanError(file, 1, "items", "empty file")
    seq = _item_list(file, root)
    header: list[str] = []
    table: list[tuple[int, dict[str, str]]] = []
    for node in seq.value:
        if not isinstance(node, yaml.MappingNode):
            raise PlanError(file, _line(node), "item", "expected a mapping of column: value")
        row: dict[str, str] = {}
        for k, v in node.value:
            name = k.value if isinstance(k, yaml.ScalarNode) else "?"
            if name not in CSV_COLUMNS:
                raise PlanError(file, _line(k), str(name), f"unknown column (known: "
                                                           f"{', '.join(CSV_COLUMNS)})")
            if name in row:
                raise PlanError(file, _line(k), name, "given twice in one item")
            if not isinstance(v, yaml.ScalarNode):
                raise PlanError(file, _line(v), name, "expected a plain value")
            row[name] = "" if v.tag == _NULL else _SPECIAL.get(v.value.lower(), v.value)
            if name not in header:
                header.append(name)
        table.append((_line(node), row))
    return items_from_table(file, _line(seq), header, table)
