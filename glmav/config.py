"""Strict TOML loading into frozen dataclasses.

Every parameter file of the project (vehicle, scenario, controller preset) goes through
:func:`load_dataclass`: a missing key, an unknown key or a value of the wrong type is a
:class:`ConfigError` whose message names the file and the key. Physical validation (mass > 0 ...)
is the dataclass's own ``validate()`` method, whose ``ValueError`` is re-raised with the file name.

Nested dataclass fields map to TOML tables; ``tuple[float, ...]`` fields map to arrays; fields
with a default may be omitted.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on 3.10 only
    import tomli as tomllib

T = TypeVar("T")


class ConfigError(ValueError):
    """A parameter file or table is invalid; the message names the file and the key."""


def require_positive(obj: Any, *names: str) -> None:
    """ValueError ``key 'NAME': must be > 0, got V`` for the first named field of ``obj`` that
    is not > 0 (NaN is not); a None field (an optional key left out) passes. For the
    ``validate()`` of config dataclasses, whose errors the loader prefixes with the file."""
    for name in names:
        v = getattr(obj, name)
        if v is not None and not v > 0.0:
            raise ValueError(f"key {name!r}: must be > 0, got {v!r}")


def require_nonnegative(obj: Any, *names: str) -> None:
    """As :func:`require_positive`, for >= 0."""
    for name in names:
        v = getattr(obj, name)
        if v is not None and not v >= 0.0:
            raise ValueError(f"key {name!r}: must be >= 0, got {v!r}")


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file; a missing file or a syntax error is a ConfigError naming the file."""
    p = Path(path)
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{p}: file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: invalid TOML: {exc}") from None


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _coerce(value: Any, tp: Any, where: str) -> Any:
    """Check ``value`` against annotation ``tp`` and return it converted (int -> float)."""
    origin = typing.get_origin(tp)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {type(value).__name__} {value!r}")
        v = float(value)
        if not math.isfinite(v):
            raise ConfigError(f"{where}: must be finite, got {value!r}")
        return v
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {type(value).__name__} {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true/false, got {type(value).__name__} {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {type(value).__name__} {value!r}")
        return value
    if origin is typing.Literal:
        allowed = typing.get_args(tp)
        if value not in allowed:
            raise ConfigError(f"{where}: must be one of {list(allowed)}, got {value!r}")
        return value
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(value, arg, where)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[-1] if errors else f"{where}: invalid value {value!r}")
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list):
            raise ConfigError(f"{where}: expected an array, got {type(value).__name__}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{where}: expected {len(args)} elements, got {len(value)}")
        pairs = enumerate(zip(value, args, strict=True))
        return tuple(_coerce(v, a, f"{where}[{i}]") for i, (v, a) in pairs)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a table, got {type(value).__name__}")
        return _build(tp, value, where)
    raise ConfigError(f"{where}: unsupported field type {_type_name(tp)}")  # pragma: no cover


def _build(cls: type[T], table: dict[str, Any], where: str) -> T:
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(table) - set(fields))
    if unknown:
        raise ConfigError(f"{where}: unknown key {unknown[0]!r} (known: {', '.join(fields)})")
    kwargs = {}
    for name, f in fields.items():
        key_where = f"{where}: key {name!r}" if ":" not in where else f"{where}.{name}"
        if name not in table:
            no_default = (
                f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
            )
            if no_default:
                raise ConfigError(f"{key_where}: missing")
            continue
        kwargs[name] = _coerce(table[name], hints[name], key_where)
    obj = cls(**kwargs)
    validate = getattr(obj, "validate", None)
    if validate is not None:
        try:
            validate()
        except ValueError as exc:
            raise ConfigError(f"{where}: {exc}") from None
    return obj


def from_table(cls: type[T], table: dict[str, Any], source: str = "<table>") -> T:
    """Build dataclass ``cls`` from a parsed TOML table, strictly (see module doc)."""
    return _build(cls, table, source)


def load_dataclass(cls: type[T], path: str | Path) -> T:
    """Load TOML file ``path`` into dataclass ``cls``, strictly (see module doc)."""
    return _build(cls, read_toml(path), str(path))


def to_table(obj: Any) -> dict[str, Any]:
    """The inverse of :func:`from_table`: a dataclass as a TOML-ready dict."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            v = to_table(v)
        elif isinstance(v, tuple):
            v = list(v)
        if v is not None:
            out[f.name] = v
    return out


def toml_value(v: Any) -> str:
    """One TOML value: bool, int, float, string, or an array of them."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def dump_toml(table: dict[str, Any]) -> str:
    """TOML text of a table: scalars and arrays (None skipped), then sub-tables and arrays of
    tables, nested (what to_table yields and tomllib reads back)."""
    lines: list[str] = []

    def emit(prefix: str, t: dict[str, Any]) -> None:
        subs = []
        for k, v in t.items():
            if isinstance(v, dict):
                subs.append((k, v))
            elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
                subs.append((k, v))
            elif v is not None:
                lines.append(f"{k} = {toml_value(v)}")
        for k, v in subs:
            name = f"{prefix}{k}"
            if isinstance(v, dict):
                lines.append(f"\n[{name}]")
                emit(name + ".", v)
            else:
                for item in v:
                    lines.append(f"\n[[{name}]]")
                    emit(name + ".", item)

    emit("", table)
    return "\n".join(lines) + "\n"
