"""Lazy imports of the ``learn`` extra's packages (torch, gymnasium, matplotlib)."""

from __future__ import annotations

import importlib
from types import ModuleType

from dime_cli.errors import DimeError

INSTALL_HINT = "install the learn extra: pip install 'dime-cli[learn]'"


def require(module: str) -> ModuleType:
    """Import ``module`` (torch, gymnasium, matplotlib...) or raise a one-line DimeError saying how to install it."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise DimeError(f"{module} is not installed; {INSTALL_HINT}") from None
