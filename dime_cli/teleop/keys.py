"""Operator keys from the terminal (and the viewer): start, save and discard episodes without a mouse."""

from __future__ import annotations

import os
import queue
import select
import sys
import threading

START, SAVE, DISCARD, QUIT = "start", "save", "discard", "quit"
KEYMAP = {" ": START, "\n": START, "\r": START, "s": SAVE, "d": DISCARD, "q": QUIT, "\x1b": QUIT}
"""Key -> action: space/Enter start an episode, s saves it now, d discards it, q or Esc quits."""
VIEWER_KEYMAP = {32: START, 257: START, 83: SAVE, 68: DISCARD, 81: QUIT}
"""GLFW key codes of the same keys in the MuJoCo viewer (space, Enter, S, D, Q)."""
HINT = "[space] start  [s] save  [d] discard  [q] quit"


class KeyReader:
    """Collects actions from a terminal in cbreak mode (when stdin is a TTY) and from :meth:`push`."""

    def __init__(self, enabled: bool | None = None, interactive: bool | None = None) -> None:
        self.actions: queue.Queue[str] = queue.Queue()
        self.enabled = sys.stdin.isatty() if enabled is None else enabled
        self.interactive = self.enabled if interactive is None else interactive
        """Whether an operator is there to press keys (episodes then wait for the start key)."""
        self._stop = threading.Event()
        self._saved = None
        self._thread: threading.Thread | None = None

    def __enter__(self) -> KeyReader:
        if self.enabled:
            import termios
            import tty

            fd = sys.stdin.fileno()
            self._saved = termios.tcgetattr(fd)
            tty.setcbreak(fd)
            self._thread = threading.Thread(target=self._read, args=(fd,), daemon=True, name="dime-keys")
            self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        if self._saved is not None:
            import termios

            termios.tcsetattr(sys.stdin.fileno(), termios.TCSADRAIN, self._saved)

    def _read(self, fd: int) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([fd], [], [], 0.1)
            if ready:
                key = os.read(fd, 1).decode(errors="ignore").lower()
                if key in KEYMAP:
                    self.actions.put(KEYMAP[key])

    def push(self, action: str) -> None:
        """Queue an action (viewer key callbacks, tests)."""
        self.actions.put(action)

    def viewer_callback(self, keycode: int) -> None:
        """A ``key_callback`` for ``mujoco.viewer.launch_passive``."""
        if keycode in VIEWER_KEYMAP:
            self.actions.put(VIEWER_KEYMAP[keycode])

    def poll(self) -> str | None:
        """The next action, or None."""
        try:
            return self.actions.get_nowait()
        except queue.Empty:
            return None
