"""The one Ctrl-C rule: the work in progress is kept (marked interrupted), what was saved is said, exit code 130.

Code that catches a KeyboardInterrupt to finish its work cleanly calls :func:`note` (with what it saved); the
``dime`` entry point then exits 130 and prints the saved list, whatever the command returned.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType

_state: dict[str, object] = {"interrupted": False, "pending": False, "saved": []}


def reset() -> None:
    """Forget any earlier interrupt (the start of a command)."""
    _state["interrupted"] = _state["pending"] = False
    _state["saved"] = []


def note(saved: str | None = None) -> None:
    """Record that Ctrl-C ended the work, and optionally what was kept (e.g. ``episodes/x.mcap (interrupted)``);
    the interrupt has been handled, so :func:`check` does not raise it again."""
    _state["interrupted"] = True
    _state["pending"] = False
    if saved:
        _saved().append(saved)


def check() -> None:
    """Raise the KeyboardInterrupt of a Ctrl-C that nobody has handled yet: long loops (training epochs, RL
    iterations) call it once per pass. Python ignores an exception raised in a finalizer, so a Ctrl-C that arrives
    while a ``__del__`` or a weakref callback runs loses its KeyboardInterrupt ("Exception ignored in ...") and the
    work would go on; the flag the handler set is not lost (a ``dime train`` under a loaded suite kept training after
    Ctrl-C, 2026-12-24)."""
    if _state["pending"]:
        _state["pending"] = False
        raise KeyboardInterrupt


def interrupted() -> bool:
    """Whether Ctrl-C ended the current command's work."""
    return bool(_state["interrupted"])


def _saved() -> list[str]:
    saved = _state["saved"]
    assert isinstance(saved, list)
    return saved


def summary() -> str:
    """What was kept, for the last line (empty when nothing was)."""
    items = _saved()
    return "kept " + ", ".join(items) if items else ""


def _on_sigint(signum: int, frame: FrameType | None) -> None:
    _state["interrupted"] = _state["pending"] = True
    raise KeyboardInterrupt


def install() -> None:
    """Make Ctrl-C set the flag before it raises KeyboardInterrupt (main thread only)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, _on_sigint)


@contextlib.contextmanager
def ends_here() -> Iterator[None]:
    """A block that Ctrl-C ends cleanly: the interrupt is noted and goes no further (what follows the block runs)."""
    try:
        yield
    except KeyboardInterrupt:
        note()
