"""Bring-up tools that never enable the servos: ask a hand who it is, and watch the frames on a bus."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import can
import numpy as np

from dime_cli.can import protocol as P
from dime_cli.errors import DimeError


@dataclass
class HandReport:
    """What a hand says about itself (answers to RTR requests only)."""

    info: P.HandInfo
    serial: str | None
    positions: np.ndarray
    """Joint angles (rad), NaN where a finger did not answer."""
    temperatures: np.ndarray
    """Joint temperatures (degC), NaN where a finger did not answer."""


def query_hand(bus: can.BusABC, device_id: int = 0, timeout: float = 0.5) -> HandReport:
    """Request info, serial, positions and temperatures; raises DimeError if the hand does not answer."""
    requests = [
        P.RTR_INFO,
        P.RTR_SERIAL,
        *(P.RTR_POSITION + f for f in range(4)),
        *(P.RTR_TEMPERATURE + f for f in range(4)),
    ]
    info, serial = None, None
    q, temps = np.full(P.N_JOINTS, np.nan), np.full(P.N_JOINTS, np.nan)
    pending = set(requests)
    for command in requests:
        bus.send(P.encode_request(command, device_id))
    deadline = time.perf_counter() + timeout
    while pending and time.perf_counter() < deadline:
        msg = bus.recv(timeout=max(0.0, deadline - time.perf_counter()))
        if msg is None:
            break
        try:
            frame = P.decode_feedback(msg, device_id)
        except P.MalformedFrame:
            continue
        match frame:
            case P.HandInfo():
                info = frame
                pending.discard(P.RTR_INFO)
            case P.SerialNumber(text):
                serial = text
                pending.discard(P.RTR_SERIAL)
            case P.PositionFeedback(f):
                q[4 * f : 4 * f + 4] = frame.radians
                pending.discard(P.RTR_POSITION + f)
            case P.TemperatureFeedback(f, celsius):
                temps[4 * f : 4 * f + 4] = celsius
                pending.discard(P.RTR_TEMPERATURE + f)
    if info is None:
        raise DimeError(
            f"no Allegro hand answered the info request on {bus.channel_info} (device id {device_id}, "
            f"{timeout:g} s): is it powered and the bus at 1 Mbit/s?"
        )
    return HandReport(info, serial, q, temps)


@dataclass
class IdStats:
    """Traffic of one CAN identifier."""

    count: int = 0
    first: float = 0.0
    last: float = 0.0
    text: str = ""
    """The latest frame, described."""

    @property
    def rate_hz(self) -> float:
        return (self.count - 1) / (self.last - self.first) if self.count > 1 and self.last > self.first else 0.0


@dataclass
class BusMonitor:
    """Counts and decodes every frame seen on a bus, per identifier."""

    ids: dict[tuple[int, bool, bool], IdStats] = field(default_factory=dict)
    """Keyed by (arbitration id, remote, error frame)."""
    frames: int = 0
    not_allegro: int = 0

    def add(self, msg: can.Message) -> None:
        key = (msg.arbitration_id, msg.is_remote_frame, msg.is_error_frame)
        stats = self.ids.setdefault(key, IdStats(first=msg.timestamp))
        stats.count += 1
        stats.last = msg.timestamp
        stats.text = "error frame" if msg.is_error_frame else P.describe(msg)
        self.frames += 1
        self.not_allegro += stats.text.endswith("(not an Allegro frame)")

    def watch(self, bus: can.BusABC, seconds: float) -> None:
        """Read frames for ``seconds``."""
        deadline = time.perf_counter() + seconds
        while (left := deadline - time.perf_counter()) > 0:
            msg = bus.recv(timeout=min(left, 0.05))
            if msg is not None:
                self.add(msg)

    def rows(self) -> list[tuple[str, int, float, str]]:
        """(id, count, rate Hz, latest frame) sorted by identifier."""
        return [
            (f"0x{k[0]:03x}{' RTR' if k[1] else ''}{' ERR' if k[2] else ''}", s.count, s.rate_hz, s.text)
            for k, s in sorted(self.ids.items())
        ]


def watch_bus(
    bus: can.BusABC,
    monitor: BusMonitor,
    should_stop: Callable[[], bool],
    step: Callable[[], object] | None = None,
    tick: Callable[[], None] | None = None,
) -> None:
    """Decode every frame on ``bus`` into ``monitor`` until ``should_stop()``. ``step`` (a controller making the
    traffic, ``dime can monitor --demo``) runs once per pass, and then the bus is drained without waiting; without it
    a pass waits up to 50 ms for a frame. ``tick`` runs after each pass (a live table)."""
    while not should_stop():
        if step is not None:
            step()
        msg = bus.recv(timeout=0.0 if step is not None else 0.05)
        while msg is not None:
            monitor.add(msg)
            msg = bus.recv(timeout=0.0)
        if tick is not None:
            tick()
