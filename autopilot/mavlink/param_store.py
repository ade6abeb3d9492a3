"""Persistent parameter overrides: a small TOML file the next start reads.

The file holds only the values that differ from the base (the preset and the FlightConfig
defaults), as PX4 keeps only non-default parameters, in two tables named after the dataclasses'
field names (units in the names)::

    [gains]
    cp_per_s = 5.0
    [flight]
    land_speed_m_s = 0.3

Loading is strict (glmav.config.from_table): an unknown key or a value that fails the
dataclass's ``validate()`` is a ConfigError naming the file and the key. Writes are atomic
(temporary file + rename) so a crash never leaves half a file.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any, TypeVar

from glmav.config import ConfigError, dump_toml, from_table, read_toml, to_table

T = TypeVar("T")
TABLES = ("gains", "flight")


def overrides(current: Any, base: Any) -> dict[str, Any]:
    """The fields of dataclass ``current`` whose values differ from ``base``."""
    return {f.name: getattr(current, f.name) for f in dataclasses.fields(current)
            if getattr(current, f.name) != getattr(base, f.name)}


def apply_overrides(base: T, table: dict[str, Any], source: str) -> T:
    """``base`` with the fields of ``table`` replaced, validated strictly."""
    merged = to_table(base)
    merged.update(table)
    return from_table(type(base), merged, source)


class ParamStore:
    """The overrides file at ``path`` (missing file = no overrides)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def read(self) -> dict[str, dict[str, Any]]:
        if not self.path.exists():
            return {name: {} for name in TABLES}
        raw = read_toml(self.path)
        unknown = sorted(set(raw) - set(TABLES))
        if unknown:
            raise ConfigError(f"{self.path}: unknown table {unknown[0]!r} (known: gains, flight)")
        out = {}
        for name in TABLES:
            table = raw.get(name, {})
            if not isinstance(table, dict):
                raise ConfigError(f"{self.path}: key {name!r}: expected a table")
            out[name] = table
        return out

    def load(self, gains: T, flight: Any) -> tuple[T, Any]:
        """(gains, flight) with the file's overrides applied (strict; ConfigError on errors)."""
        tables = self.read()
        return (apply_overrides(gains, tables["gains"], f"{self.path} [gains]"),
                apply_overrides(flight, tables["flight"], f"{self.path} [flight]"))

    def save(self, gains: Any, flight: Any, base_gains: Any, base_flight: Any) -> None:
        """Write the overrides of (gains, flight) against their bases, atomically."""
        text = dump_toml({"gains": overrides(gains, base_gains),
                          "flight": overrides(flight, base_flight)})
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(self.path.name + ".tmp")
        tmp.write_text(text)
        os.replace(tmp, self.path)
