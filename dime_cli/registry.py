"""One registry style for everything chosen by name: tasks, backends, retargeters, policies, learners, gaits.

An entry registers itself beside its implementation with the :meth:`Registry.register` decorator. A registry may
name plug-in modules that hold entries but are too heavy to import up front (the CAN backend needs python-can);
they are imported on the first look-up of a name not yet registered, so ``dime --help`` stays light.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator, Sequence
from typing import Generic, TypeVar

from dime_cli.errors import ConfigError, DimeError

T = TypeVar("T")


class Registry(Generic[T]):
    """Names -> entries of one kind; an unknown name raises a :class:`ConfigError` listing the valid ones:
    ``unknown task 'juggle' (tasks: flip, spin, rotate)``."""

    def __init__(self, kind: str, plugins: tuple[str, ...] = ()) -> None:
        self.kind = kind
        """What the entries are, for error messages ("task", "backend", ...)."""
        self.plugins = plugins
        """Modules imported on the first look-up; each registers its own entries."""
        self._entries: dict[str, T] = {}
        self._loaded = not plugins
        self._missing: list[str] = []
        """Why plug-in modules could not be imported (a missing extra's one-line error each), in plug-in order."""

    def register(self, name: str) -> Callable[[T], T]:
        """Decorator: register the decorated class or function under ``name`` (a name is registered once)."""

        def add(entry: T) -> T:
            self.add(name, entry)
            return entry

        return add

    def add(self, name: str, entry: T) -> None:
        """Register ``entry`` under ``name``; registering another entry under a taken name is an error."""
        known = self._entries.get(name)
        if (
            known is not None
            and known is not entry
            and getattr(known, "__qualname__", None) != getattr(entry, "__qualname__", object())
        ):
            raise ValueError(f"{self.kind} {name!r} is registered twice")
        self._entries[name] = entry

    def _load(self) -> None:
        if not self._loaded:
            self._loaded = True
            for module in self.plugins:
                try:
                    importlib.import_module(module)
                except DimeError as exc:  # a plug-in of an extra that is not installed: the others still register
                    if str(exc) not in self._missing:
                        self._missing.append(str(exc))

    def get(self, name: str) -> T:
        """The entry registered under ``name`` (plug-in modules are imported only when it is not yet known)."""
        if name not in self._entries:
            self._load()
        try:
            return self._entries[name]
        except KeyError:
            raise self.unknown(name) from None

    def unknown(self, name: str, also: Sequence[str] = ()) -> ConfigError:
        """The one-line error for a name that is not registered, listing the names that are (and ``also``, more
        names the caller accepts); when a plug-in module could not be imported (an extra that is not installed,
        which may hold the name), it says what that module needs."""
        known = f"{self.kind}s: {', '.join([*self.names(), *also])}"
        if self._missing:
            why = self._missing[0]
            return ConfigError(f"{self.kind} {name!r} is not available here ({known}); others need: {why}")
        return ConfigError(f"unknown {self.kind} {name!r} ({known})")

    def names(self) -> list[str]:
        """The registered names: those of the plug-in modules in the plug-ins' order, the others after them, each
        module's in registration order (so the order does not depend on which module was imported first)."""
        self._load()
        rank = {module: i for i, module in enumerate(self.plugins)}

        def where(name: str) -> int:
            return rank.get(getattr(self._entries[name], "__module__", ""), len(rank))

        return sorted(self._entries, key=where)

    def items(self) -> Iterator[tuple[str, T]]:
        """(name, entry) pairs, in the order of :meth:`names`."""
        return iter([(name, self._entries[name]) for name in self.names()])

    def __iter__(self) -> Iterator[str]:
        """The registered names, in the order of :meth:`names`."""
        return iter(self.names())

    def __contains__(self, name: object) -> bool:
        self._load()
        return name in self._entries
