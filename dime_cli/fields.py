"""Reading fields of parsed data files (TOML hand files, JSON profiles) and ``--option KEY=VALUE`` settings of
typed configs, with one-line errors that name them."""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Mapping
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


def config_options(owner: str, cls: type, options: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``options`` checked against the fields of the dataclass ``cls`` and converted to their declared types (a
    list for a tuple field, ``3`` for a float one), the one check behind every ``--option KEY=VALUE`` (task options,
    learner and RL configs, gait parameters). ``owner`` starts each error: "task 'rotate' has no option 'angle'
    (options: ...)", "bc: option 'epochs' must be a whole number, got 'abc'". A field that is itself a dataclass
    takes a table, its fields named ``field.sub`` in the errors (``prefix``)."""
    fields = [f.name for f in dataclasses.fields(cls) if f.init]
    unknown = sorted(set(options) - set(fields))
    if unknown:
        known = ", ".join(prefix + f for f in fields)
        raise ConfigError(f"{owner} has no option '{prefix}{unknown[0]}' (options: {known})")
    hints = typing.get_type_hints(cls)
    return {key: coerce_option(owner, prefix + key, value, hints[key]) for key, value in options.items()}


def coerce_option(owner: str, key: str, value: Any, hint: Any) -> Any:
    """One option's value as the type ``hint`` declares (bool, int, float, str, tuples and lists of them, a union
    with None, a nested dataclass given as a table); anything else passes as it is."""
    if dataclasses.is_dataclass(hint) and isinstance(hint, type) and isinstance(value, Mapping):
        return hint(**config_options(owner, hint, value, f"{key}."))
    try:
        return _coerce(value, hint)
    except _Mismatch as exc:
        raise ConfigError(f"{owner}: option '{key}' must be {exc}, got {value!r}") from None


class _Mismatch(Exception):
    """What a value should have been (the message's "must be ..." part)."""


def _coerce(value: Any, hint: Any) -> Any:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        kinds = [a for a in args if a is not type(None)]
        for kind in kinds:
            try:
                return _coerce(value, kind)
            except _Mismatch:
                continue
        raise _Mismatch(" or ".join(_describe(k) for k in kinds) + (" or null" if type(None) in args else ""))
    if origin in (tuple, list):
        if not isinstance(value, list | tuple):
            raise _Mismatch(_describe(hint))
        if origin is tuple and args and args[-1] is not Ellipsis and len(value) != len(args):
            raise _Mismatch(_describe(hint))
        try:
            items = [_coerce(x, args[0] if args else Any) for x in value]
        except _Mismatch:
            raise _Mismatch(_describe(hint)) from None
        return tuple(items) if origin is tuple else items
    if hint is bool:
        if not isinstance(value, bool):
            raise _Mismatch("true or false")
        return value
    if hint is int:
        if not (_is_number(value) and float(value).is_integer()):
            raise _Mismatch("a whole number")
        return int(value)
    if hint is float:
        if not _is_number(value):
            raise _Mismatch("a number")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise _Mismatch("a string")
        return value
    return value


def _describe(hint: Any) -> str:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (tuple, list):
        kind = args[0] if args else Any
        plural = {int: "whole numbers", float: "numbers", str: "strings", bool: "booleans"}.get(kind, "values")
        if origin is tuple and args and args[-1] is not Ellipsis:
            return f"{len(args)} {plural}"
        return f"a list of {plural}"
    named = {bool: "true or false", int: "a whole number", float: "a number", str: "a string"}
    return named.get(hint, hint.__name__ if isinstance(hint, type) else str(hint))


def field_docs(cls: type) -> dict[str, str]:
    """Field name -> the docstring written under it, for a dataclass and its dataclass bases (``dime sim --info``
    and the docs read them, so a field is documented once, in its code)."""
    import ast
    import inspect
    import textwrap

    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        except (OSError, TypeError):
            continue
        body = tree.body[0].body  # type: ignore[attr-defined]
        for node, after in zip(body, body[1:], strict=False):
            if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
                if isinstance(after, ast.Expr) and isinstance(after.value, ast.Constant):
                    docs[node.target.id] = " ".join(str(after.value.value).split())
    return docs
