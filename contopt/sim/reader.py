"""Typed reading of one TOML table of a scenario file, every error naming file and field.

:class:`TableReader` wraps a table (``where`` names the file, ``prefix`` the table's
path in it, e.g. ``stack[1]``) and reads each field as the type asked, with its
default and range; anything else raises :class:`~contopt.exceptions.ScenarioError`
``"<file>: <table>.<field>: expected <what>, got <value>"``, one line.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from contopt.exceptions import ScenarioError


def show(v: Any) -> str:
    """``repr(v)``, cut to 60 characters."""
    s = repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


class TableReader:
    """Typed access to one TOML table, raising ScenarioError with file and field."""

    def __init__(self, where: str, data: Any, prefix: str) -> None:
        self.where = where
        self.data = data if data is not None else {}
        self.prefix = prefix

    def field(self, key: str) -> str:
        return f"{self.prefix}.{key}" if self.prefix else key

    def fail(self, key: str, expected: str, got: Any) -> ScenarioError:
        return ScenarioError(
            f"{self.where}: {self.field(key)}: expected {expected}, got {show(got)}"
        )

    def get(self, key: str) -> Any:
        return self.data.get(key) if isinstance(self.data, dict) else None

    def only(self, keys: set[str]) -> None:
        if not isinstance(self.data, dict):
            raise ScenarioError(
                f"{self.where}: {self.prefix}: expected a table, got {show(self.data)}"
            )
        extra = sorted(set(self.data) - keys)
        if extra:
            raise ScenarioError(
                f"{self.where}: {self.field(extra[0])}: unknown field (expected one of "
                f"{', '.join(sorted(keys))})"
            )

    def table(self, key: str) -> TableReader:
        v = self.get(key)
        if v is not None and not isinstance(v, dict):
            raise self.fail(key, "a table", v)
        return TableReader(self.where, v or {}, self.field(key))

    def string(self, key: str, default: str | None) -> str:
        v = self.get(key)
        if v is None:
            if default is None:
                raise self.fail(key, "a string", None)
            return default
        if not isinstance(v, str):
            raise self.fail(key, "a string", v)
        return v

    def choice(self, key: str, options: tuple[str, ...], default: str | None) -> str:
        v = self.get(key)
        if v is None and default is not None:
            return default
        if not isinstance(v, str) or v not in options:
            raise self.fail(key, f"one of {', '.join(repr(o) for o in options)}", v)
        return v

    def number(
        self,
        key: str,
        default: float | None,
        *,
        positive: bool = False,
        nonneg: bool = False,
        maximum: float | None = None,
        optional: bool = False,
    ) -> Any:
        v = self.get(key)
        if v is None:
            if default is None and not optional:
                raise self.fail(key, "a number", None)
            return default
        if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
            raise self.fail(key, "a finite number", v)
        if positive and v <= 0:
            raise self.fail(key, "a number > 0", v)
        if nonneg and v < 0:
            raise self.fail(key, "a number >= 0", v)
        if maximum is not None and v > maximum:
            raise self.fail(key, f"a number <= {maximum:g}", v)
        return float(v)

    def boolean(self, key: str, default: bool) -> bool:
        v = self.get(key)
        if v is None:
            return default
        if not isinstance(v, bool):
            raise self.fail(key, "true or false", v)
        return v

    def integer(self, key: str, default: int) -> int:
        v = self.get(key)
        if v is None:
            return default
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.fail(key, "an integer", v)
        return int(v)

    def vector(self, key: str, size: int | None, optional: bool = False) -> Any:
        v = self.get(key)
        if v is None:
            if optional:
                return None
            raise self.fail(
                key, "a list of numbers" if size is None else f"a list of {size} numbers", None
            )
        ok = isinstance(v, list) and all(
            isinstance(x, int | float) and not isinstance(x, bool) and np.isfinite(x) for x in v
        )
        if not ok or (size is not None and len(v) != size) or not v:
            what = (
                "a non-empty list of finite numbers"
                if size is None
                else f"a list of {size} finite numbers"
            )
            raise self.fail(key, what, v)
        return tuple(float(x) for x in v)

    def points(self, key: str, dim: int, at_least: int) -> tuple[tuple[float, ...], ...]:
        v = self.get(key)
        ok = isinstance(v, list) and all(
            isinstance(p, list)
            and len(p) == dim
            and all(
                isinstance(x, int | float) and not isinstance(x, bool) and np.isfinite(x) for x in p
            )
            for p in v
        )
        if not ok or len(v) < at_least:
            raise self.fail(key, f"a list of at least {at_least} points [x, y, z] [m]", v)
        return tuple(tuple(float(x) for x in p) for p in v)
