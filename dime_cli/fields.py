"""Reading fields of parsed data files (TOML hand files, JSON profiles) with one-line errors that name them."""

from __future__ import annotations

from typing import Any

import numpy as np

from dime_cli.errors import ConfigError

_MISSING: Any = object()


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


class Fields:
    """Dotted-key access to a parsed document; every problem is a :class:`ConfigError` naming file and field."""

    def __init__(self, raw: Any, source: str, prefix: str = "", what: str = "a table") -> None:
        if not isinstance(raw, dict):
            where = f"field '{prefix.rstrip('.')}'" if prefix else "the document"
            raise ConfigError(f"{source}: {where} must be {what}")
        self.raw, self.source, self.prefix = raw, source, prefix

    def _name(self, key: str) -> str:
        return f"{self.prefix}{key}"

    def _fail(self, key: str, problem: str) -> ConfigError:
        return ConfigError(f"{self.source}: field '{self._name(key)}' {problem}")

    def lookup(self, key: str, default: Any = _MISSING) -> Any:
        """The value at a dotted key; ``default`` when absent, else a "missing field" error."""
        node: Any = self.raw
        for part in key.split("."):
            if not isinstance(node, dict) or part not in node:
                if default is not _MISSING:
                    return default
                raise ConfigError(f"{self.source}: missing field '{self._name(key)}'")
            node = node[part]
        return node

    def get(self, key: str, kind: type) -> Any:
        """A value of one Python type (str, list, dict, ...)."""
        value = self.lookup(key)
        if not isinstance(value, kind):
            raise self._fail(key, f"must be a {kind.__name__}, got {type(value).__name__}")
        return value

    def number(self, key: str, minimum: float | None = None, default: Any = _MISSING) -> float:
        """A finite number, optionally >= ``minimum``."""
        value = self.lookup(key, default)
        if not _is_number(value) or not np.isfinite(value):
            raise self._fail(key, f"must be a finite number, got {value!r}")
        if minimum is not None and value < minimum:
            raise self._fail(key, f"must be >= {minimum}, got {value}")
        return float(value)

    def vector(self, key: str, n: int, positive: bool = False, nonnegative: bool = False) -> np.ndarray:
        """A list of ``n`` finite numbers, as a read-only array."""
        arr = self._numbers(key, self.lookup(key), n)
        if positive and np.any(arr <= 0):
            raise self._fail(key, "must be all > 0")
        if nonnegative and np.any(arr < 0):
            raise self._fail(key, "must be all >= 0")
        arr.setflags(write=False)
        return arr

    def matrix(self, key: str, shape: tuple[int, int]) -> np.ndarray:
        """A list of ``shape[0]`` rows of ``shape[1]`` finite numbers."""
        value = self.lookup(key)
        if not isinstance(value, list) or len(value) != shape[0]:
            raise self._fail(key, f"must be a list of {shape[0]} rows of {shape[1]} numbers")
        return np.array([self._numbers(f"{key}[{i}]", row, shape[1]) for i, row in enumerate(value)])

    def _numbers(self, key: str, value: Any, n: int) -> np.ndarray:
        ok = isinstance(value, list) and len(value) == n and all(_is_number(x) for x in value)
        if not ok or not np.all(np.isfinite(np.asarray(value, dtype=float))):
            raise self._fail(key, f"must be a list of {n} finite numbers")
        return np.asarray(value, dtype=float)
