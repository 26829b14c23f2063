"""Precise periodic timing for real-time control loops, and a thread that runs the controller at 300 Hz."""

from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Callable

import numpy as np

from dime_cli.control.backend import HandBackend, JointState


def realtime_thread(priority: int) -> bool:
    """Give the calling thread SCHED_FIFO ``priority``; False (thread unchanged) when 0 or not permitted."""
    if priority <= 0 or not hasattr(os, "sched_setscheduler"):
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))  # 0: this thread, on Linux
    except OSError as exc:
        logging.getLogger("dime.control").warning(
            "real-time priority %d not permitted (%s): running at normal priority", priority, exc)
        return False
    return True


class PeriodicClock:
    """Ticks every ``period`` seconds on ``time.perf_counter``: sleeps most of the wait, spins the last bit.

    ``time.sleep`` alone overshoots by 50-100 us on Linux and more under load; spinning the final ``spin`` seconds
    keeps the p99 period within a few percent of 3.33 ms at the cost of a little CPU.
    """

    def __init__(self, period: float, spin: float = 3e-4) -> None:
        self.period = period
        self.spin = spin
        self.next = time.perf_counter() + period
        self.overruns = 0

    def wait(self) -> float:
        """Block until the next tick; returns the tick time. A late tick re-anchors instead of bursting."""
        now = time.perf_counter()
        remaining = self.next - now
        if remaining > self.spin:
            time.sleep(remaining - self.spin)
        while time.perf_counter() < self.next:
            pass
        tick = self.next
        self.next += self.period
        if time.perf_counter() > self.next:  # fell a whole period behind: skip ahead rather than catch up
            self.overruns += 1
            self.next = time.perf_counter() + self.period
        return tick


class ControlThread(threading.Thread):
    """Runs ``step()`` back to back (the backend's ``wait`` sets the pace) until stopped; records period times.

    ``step`` is normally ``HandController.step(backend)``; ``lock`` is held during each step so that a renderer or
    recorder can read the simulation state consistently, and released while ``pace`` (if given) waits for the
    next tick: a simulated hand steps instantly, then sleeps out the period outside the lock. An exception in the
    loop stops the backend and is kept in :attr:`error` for the caller to re-raise.
    """

    def __init__(self, step: Callable[[], JointState], backend: HandBackend, lock: threading.Lock,
                 on_state: Callable[[JointState], None] | None = None, max_samples: int = 100_000,
                 rt_priority: int = 0, pace: Callable[[], object] | None = None) -> None:
        super().__init__(name="dime-control", daemon=True)
        self.step, self.backend, self.lock, self.on_state = step, backend, lock, on_state
        self.stop_event = threading.Event()
        self.stamps: list[float] = []
        self.max_samples = max_samples
        self.error: BaseException | None = None
        self.steps = 0
        self.state: JointState | None = None
        self.rt_priority = rt_priority
        self.pace = pace
        self.realtime = False

    def run(self) -> None:
        self.realtime = realtime_thread(self.rt_priority)
        try:
            while not self.stop_event.is_set():
                with self.lock:
                    self.state = self.step()
                if self.pace is not None:  # wait for the next tick without the lock, so readers get their turn
                    self.pace()
                self.steps += 1
                if self.on_state is not None:
                    self.on_state(self.state)
                if len(self.stamps) < self.max_samples:
                    self.stamps.append(time.perf_counter())
        except BaseException as exc:  # noqa: BLE001 - whatever broke the loop, the hand must stop
            self.error = exc
        finally:
            self.backend.stop()

    def stop(self, timeout: float = 1.0) -> None:
        """Ask the loop to end and wait for it."""
        self.stop_event.set()
        if self.is_alive():
            self.join(timeout)

    def periods(self) -> np.ndarray:
        """Measured control periods (s)."""
        return np.diff(np.asarray(self.stamps))
