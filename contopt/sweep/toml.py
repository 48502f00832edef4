"""A small TOML writer for scenario files: what :mod:`contopt.sweep.sample` needs to write
a drawn scenario back as text (``tomllib`` only reads).

It writes the shapes a scenario file has: top-level keys with numbers, strings,
booleans and arrays; tables (``[servo]``); arrays of tables (``[[stack]]``); inside a
table, sub-tables and lists of tables as inline tables (``tasks = [{kind = "...", ...}]``,
``spheres = [{center = [...], radius = 0.1}]``). Floats are written with ``repr``, which
reads back to the same float, so ``tomllib.loads(dumps(d)) == d`` for such a ``d``.
"""

from __future__ import annotations

import json
import math
import re
from typing import Any

_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(k: str) -> str:
    return k if _BARE.match(k) else json.dumps(k)


def value(v: Any) -> str:
    """One TOML value (inline form)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} as TOML: {v!r}")


def _body(table: dict[str, Any]) -> list[str]:
    return [f"{_key(k)} = {value(v)}" for k, v in table.items()]


def _is_tables(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def dumps(data: dict[str, Any], header: str = "") -> str:
    """``data`` as TOML text, after ``header`` (written as ``#`` comment lines)."""
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    if lines:
        lines.append("")
    plain = {k: v for k, v in data.items() if not isinstance(v, dict) and not _is_tables(v)}
    lines += _body(plain)
    for k, v in data.items():
        if isinstance(v, dict):
            lines += ["", f"[{_key(k)}]", *_body(v)]
    for k, v in data.items():
        if _is_tables(v):
            for item in v:
                lines += ["", f"[[{_key(k)}]]", *_body(item)]
    return "\n".join(lines) + "\n"
