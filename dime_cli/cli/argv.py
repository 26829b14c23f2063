"""Parsing of option values the CLI shares: ``KEY=VALUE`` options, ``WIDTHxHEIGHT`` sizes, and options whose value
may be left out (``--foxglove [PORT]``: Click has no such option, so ``main`` fills the default in before parsing)."""

from __future__ import annotations

import ast
import json
from typing import Any

from dime_cli.errors import DimeError

OPTIONAL_VALUES = {"--foxglove": "8765"}
"""Option -> the value it takes when given without one."""


def fill_optional_values(argv: list[str]) -> list[str]:
    """``argv`` with the default value after each option of ``OPTIONAL_VALUES`` that is last or followed by another
    option (``--foxglove --headless`` -> ``--foxglove 8765 --headless``); everything after ``--`` is left as is."""
    out: list[str] = []
    for i, arg in enumerate(argv):
        if arg == "--":
            return out + argv[i:]
        out.append(arg)
        nxt = argv[i + 1] if i + 1 < len(argv) else None
        if arg in OPTIONAL_VALUES and (nxt is None or (nxt.startswith("-") and not nxt.lstrip("-").isdigit())):
            out.append(OPTIONAL_VALUES[arg])
    return out


def parse_size(text: str, option: str = "--view-size") -> tuple[int, int]:
    """``WIDTHxHEIGHT`` (e.g. ``640x480``) as a (width, height) tuple of even sizes from 16 to 3840 pixels."""
    parts = text.lower().replace(" ", "").split("x")
    if len(parts) != 2 or not all(p.isdigit() for p in parts):
        raise DimeError(f"{option}: expected WIDTHxHEIGHT in pixels (e.g. 640x480), got '{text}'")
    w, h = int(parts[0]), int(parts[1])
    if not (16 <= w <= 3840 and 16 <= h <= 3840) or w % 2 or h % 2:
        raise DimeError(f"{option}: width and height must be even numbers from 16 to 3840, got {w}x{h}")
    return w, h


def parse_options(pairs: list[str], example: str = "target_angle_deg=180", option: str = "--option") -> dict[str, Any]:
    """Repeated ``--option KEY=VALUE`` strings -> a dict, in every command that takes them (task options, learner
    fields). A value is read as JSON (``true``, ``null``, ``3``, ``[1, 2]``), else as a Python literal (``True``,
    ``(1, 2)``), else kept as the string itself (``estimator=lwr``); whoever takes the options checks their kinds."""
    out: dict[str, Any] = {}
    for pair in pairs:
        key, sep, text = pair.partition("=")
        key, text = key.strip(), text.strip()
        if not sep or not key:
            raise DimeError(f"{option}: expected KEY=VALUE (e.g. {example}), got '{pair}'")
        try:
            out[key] = json.loads(text)
        except json.JSONDecodeError:
            try:
                out[key] = ast.literal_eval(text)
            except (ValueError, SyntaxError):
                out[key] = text
    return out
