"""A small TOML writer for resolved problems (``ocp-chained show --format toml``).

It writes what problem files hold: tables, numbers, booleans, strings and (nested) arrays;
``None`` values are left out (TOML has no null, and a missing key means "the default").
Floats are written with :func:`repr`, which reads back to the same float, so a resolved
problem round-trips exactly through :mod:`tomllib`.
"""
from __future__ import annotations

import json
import math

__all__ = ["dumps"]


def _key(key):
    key = str(key)
    return key if key.replace("_", "").replace("-", "").isalnum() and key.isascii() else json.dumps(key)


def _value(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)  # JSON escapes are TOML basic-string escapes
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_value(v) for v in value if v is not None) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(v)}" for k, v in value.items() if v is not None) + "}"
    raise TypeError(f"cannot write {type(value).__name__} as TOML")


def dumps(data):
    """``data`` (a dict of tables and values) as TOML text."""
    lines, tables = [], []
    for key, value in data.items():
        if isinstance(value, dict):
            tables.append((key, value))
        elif value is not None:
            lines.append(f"{_key(key)} = {_value(value)}")
    for name, table in tables:
        _table(lines, _key(name), table)
    return "\n".join(lines) + "\n"


def _table(lines, name, table):
    scalars = {k: v for k, v in table.items() if not isinstance(v, dict) and v is not None}
    subtables = {k: v for k, v in table.items() if isinstance(v, dict)}
    if lines:
        lines.append("")
    lines.append(f"[{name}]")
    lines.extend(f"{_key(k)} = {_value(v)}" for k, v in scalars.items())
    for key, sub in subtables.items():
        _table(lines, f"{name}.{_key(key)}", sub)
