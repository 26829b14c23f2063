"""The emulated hand as a device of its own: an :class:`AllegroEmulator` and its bus hub in a separate process.

Why a process: an emulator in the host's process stalls whenever the host stalls (the GIL, the scheduler), so a
busy control process also silenced "the hand" and tripped its own feedback watchdog. In a process of its own the
emulated hand keeps broadcasting as a real hand would, and the host's watchdogs see what they would see on hardware.
A real hand does not share the host's CPUs; to stand in for one on a loaded machine the device process asks for
``SCHED_FIFO`` priority :data:`DEVICE_RT_PRIORITY` for all its threads (hub and emulator), and runs at normal
priority where that is not permitted (its report's ``realtime`` says which).

:func:`serve` runs a :class:`~dime_cli.can.tcpbus.CanHub` on a loopback port and the emulator as a node on it (what
``dime can emulate`` runs). :class:`EmulatedHand` starts ``python -m dime_cli.can.device`` as a child process and
talks to it through its stdin/stdout: the child prints ``ready <channel>`` once serving, then obeys one command per
line (``fault NAME``, ``clear``, ``report``: one JSON line of counters and events, ``quit``), and quits when its
stdin closes, so it never outlives the process that started it. ``--backend can --can-interface virtual`` starts
one of these (:func:`~dime_cli.can.connect.open_can_backend`).
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TextIO

from dime_cli.can.emulator import FAULTS, AllegroEmulator, EmulatorConfig
from dime_cli.can.tcpbus import CanHub, TcpCanBus
from dime_cli.errors import ConfigError, DimeError

DEVICE_RT_PRIORITY = 20
"""SCHED_FIFO priority of the device process (it sleeps between frames: a few % of one core)."""


@dataclass
class FaultPlan:
    """A fault the emulated hand injects by itself (``--can-fault NAME --can-fault-after S``)."""

    fault: str
    """One of :data:`~dime_cli.can.emulator.FAULTS`."""
    after: float = 1.0
    """Seconds after the host switches the servo on (the start of the run), >= 0."""

    def __post_init__(self) -> None:
        if self.fault not in FAULTS:
            raise ConfigError(f"--can-fault: expected one of {', '.join(FAULTS)}, got {self.fault!r}")
        if not self.after >= 0:
            raise ConfigError(f"--can-fault-after: expected seconds >= 0, got {self.after:g}")


@dataclass
class DeviceOptions:
    """What the device process is started with."""

    hand: str = "allegro_right"
    """Bundled hand name or a hand TOML file."""
    host: str = "127.0.0.1"
    """Loopback address the hub listens on."""
    port: int = 0
    """Port of the hub (0: a free one, reported in the ready line)."""
    plan: FaultPlan | None = None
    """A fault to inject by itself."""
    emulator: EmulatorConfig = field(default_factory=EmulatorConfig)
    """The emulated hand's settings."""


def report(emu: AllegroEmulator, hub: CanHub) -> dict[str, Any]:
    """Counters and the event log of a running emulated hand (JSON-ready)."""
    return {
        "channel": hub.channel,
        **emu.counts,
        "servo_on": emu.servo_on,
        "hub_frames": hub.frames,
        "hub_dropped": hub.dropped,
        "events": [[round(t, 6), what] for t, what in list(emu.events)],
    }


def serve(
    options: DeviceOptions,
    on_ready: Callable[[str], None],
    should_stop: Callable[[], bool],
    tick: Callable[[AllegroEmulator, CanHub], None] | None = None,
) -> dict[str, Any]:
    """Serve an emulated hand on a loopback TCP bus until ``should_stop()``; returns its final :func:`report`.

    ``on_ready(channel)`` runs once the hub listens and the emulator is on it; ``tick`` every 20 ms (for the fault
    plan, a live table or commands). Ctrl-C ends it too (the report's ``interrupted`` is then true).
    """
    from dime_cli.hand.description import load_hand

    desc = load_hand(options.hand)
    with CanHub(options.host, options.port) as hub:
        bus = TcpCanBus(hub.channel)
        emu = AllegroEmulator(desc, bus, config=options.emulator)
        with emu:
            on_ready(hub.channel)
            try:
                interrupted = run_device(emu, options.plan, should_stop, (lambda e: tick(e, hub)) if tick else None)
            finally:
                bus.shutdown()
            return {"interrupted": interrupted, **report(emu, hub)}


def serve_socketcan(
    hand: str,
    channel: str,
    plan: FaultPlan | None,
    should_stop: Callable[[], bool],
    tick: Callable[[AllegroEmulator], None] | None = None,
) -> dict[str, Any]:
    """Serve an emulated hand on a kernel SocketCAN interface (a vcan) until ``should_stop()`` or Ctrl-C; returns
    its final counters and events (``interrupted`` true after Ctrl-C)."""
    from dime_cli.hand.description import load_hand

    emu = AllegroEmulator(load_hand(hand), interface="socketcan", channel=channel)
    with emu:
        interrupted = run_device(emu, plan, should_stop, tick)
    counts = {"channel": channel, **emu.counts, "servo_on": emu.servo_on, "events": emu.events}
    return {"interrupted": interrupted, **counts}


def run_device(
    emu: AllegroEmulator,
    plan: FaultPlan | None,
    should_stop: Callable[[], bool],
    tick: Callable[[AllegroEmulator], None] | None = None,
) -> bool:
    """The device's own loop, every 20 ms until ``should_stop()``: start the fault ``plan`` once the host has had
    the servo on for ``plan.after`` seconds, then ``tick``. True if Ctrl-C ended it."""
    servo_on_at = None
    try:
        while not should_stop():
            time.sleep(0.02)
            if plan is not None:
                if servo_on_at is None and emu.servo_on:
                    servo_on_at = time.perf_counter()
                if servo_on_at is not None and time.perf_counter() - servo_on_at >= plan.after:
                    emu.inject(plan.fault)
                    plan = None
            if tick is not None:
                tick(emu)
    except KeyboardInterrupt:  # Ctrl-C ends the device; the report says so
        return True
    return False


# ---- the child process ----
def _main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m dime_cli.can.device", description=__doc__)
    parser.add_argument("--hand", default="allegro_right")
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=0)
    parser.add_argument("--fault", choices=FAULTS)
    parser.add_argument("--fault-after", type=float, default=1.0)
    parser.add_argument("--config", default="{}", help="EmulatorConfig fields as JSON.")
    parser.add_argument("--rt-priority", type=int, default=DEVICE_RT_PRIORITY, help="SCHED_FIFO priority (0: normal).")
    args = parser.parse_args(argv)
    realtime = False
    if args.rt_priority > 0:  # before any thread starts: the hub's and the emulator's threads inherit it
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.rt_priority))
            realtime = True
        except (OSError, AttributeError):
            pass
    commands: queue.Queue[str] = queue.Queue()

    def read_stdin() -> None:
        for line in sys.stdin:
            commands.put(line.strip())
        commands.put("quit")  # the parent closed our stdin (or died): stop

    threading.Thread(target=read_stdin, name="dime-device-stdin", daemon=True).start()
    quit_now = threading.Event()

    def tick(emu: AllegroEmulator, hub: CanHub) -> None:
        while True:
            try:
                cmd = commands.get_nowait()
            except queue.Empty:
                return
            name, _, arg = cmd.partition(" ")
            if name == "fault" and arg in FAULTS:
                emu.inject(arg)
            elif name == "clear":
                emu.clear_faults()
            elif name == "report":
                try:
                    print(json.dumps({"realtime": realtime, **report(emu, hub)}), flush=True)
                except BrokenPipeError:
                    quit_now.set()
            elif name == "quit":
                quit_now.set()
                return

    def ready(channel: str) -> None:
        print(f"ready {channel}", flush=True)

    try:
        options = DeviceOptions(
            hand=args.hand,
            host=args.host,
            port=args.port,
            plan=FaultPlan(args.fault, args.fault_after) if args.fault else None,
            emulator=EmulatorConfig(**json.loads(args.config)),
        )
        final = serve(options, ready, quit_now.is_set, tick)
    except DimeError as exc:
        print(f"error {exc}", flush=True)
        return 2
    try:
        print(json.dumps({"realtime": realtime, **final}), flush=True)
    except BrokenPipeError:  # the parent is gone: nobody to report to
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 0


# ---- the parent's handle ----
class EmulatedHand:
    """An emulated Allegro hand in a child process, serving a loopback TCP CAN bus (:attr:`channel`)."""

    def __init__(
        self,
        hand: str | Path = "allegro_right",
        plan: FaultPlan | None = None,
        config: EmulatorConfig | None = None,
        host: str = "127.0.0.1",
        port: int = 0,
        start_timeout: float = 60.0,
    ) -> None:
        self.hand, self.plan, self.config = str(hand), plan, config or EmulatorConfig()
        self.host, self.port, self.start_timeout = host, port, start_timeout
        self.channel = ""
        self.final: dict[str, Any] | None = None
        """The child's last report, after :meth:`stop`."""
        self._proc: subprocess.Popen[str] | None = None
        self._lines: queue.Queue[str | None] = queue.Queue()

    def start(self) -> EmulatedHand:
        cmd = [sys.executable, "-m", "dime_cli.can.device", "--hand", self.hand, "--host", self.host]
        cmd += ["--port", str(self.port), "--config", json.dumps(asdict(self.config))]
        if self.plan is not None:
            cmd += ["--fault", self.plan.fault, "--fault-after", repr(self.plan.after)]
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        self._proc = subprocess.Popen(
            cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=None, text=True, env=env, bufsize=1
        )
        threading.Thread(target=self._read, name="dime-device-out", daemon=True).start()
        deadline = time.perf_counter() + self.start_timeout
        while True:
            try:
                line = self._lines.get(timeout=max(0.01, deadline - time.perf_counter()))
            except queue.Empty:
                line = ""
            if line is None or time.perf_counter() > deadline:
                code = self._proc.poll()
                self.stop()
                raise DimeError(
                    f"the emulated hand did not start (exit {code})"
                    if code is not None
                    else f"the emulated hand did not start within {self.start_timeout:g} s"
                )
            if line.startswith("error "):
                self.stop()
                raise DimeError(line[len("error ") :])
            if line.startswith("ready "):
                self.channel = line.split(" ", 1)[1]
                return self

    def _read(self) -> None:
        assert self._proc is not None and self._proc.stdout is not None
        try:
            for line in self._proc.stdout:
                self._lines.put(line.rstrip("\n"))
        except (OSError, ValueError):  # stop() closed the pipe of a child that never reached EOF
            pass
        self._lines.put(None)

    def _command(self, line: str) -> None:
        proc = self._proc
        if proc is None or proc.poll() is not None or proc.stdin is None:
            raise DimeError("the emulated hand's process is not running")
        stdin: TextIO = proc.stdin
        stdin.write(line + "\n")
        stdin.flush()

    def inject(self, fault: str) -> None:
        """Start a fault now (one of :data:`~dime_cli.can.emulator.FAULTS`)."""
        if fault not in FAULTS:
            raise ConfigError(f"fault: expected one of {', '.join(FAULTS)}, got {fault!r}")
        self._command(f"fault {fault}")

    def clear(self) -> None:
        """End every fault."""
        self._command("clear")

    def report(self, timeout: float = 5.0) -> dict[str, Any]:
        """The child's counters and event log now."""
        self._command("report")
        deadline = time.perf_counter() + timeout
        while time.perf_counter() < deadline:
            try:
                line = self._lines.get(timeout=max(0.01, deadline - time.perf_counter()))
            except queue.Empty:
                break
            if line is None:
                break
            if line.startswith("{"):
                return json.loads(line)
        raise DimeError("the emulated hand did not report")

    def stop(self) -> None:
        """Quit the child (it reports last); idempotent."""
        proc = self._proc
        if proc is None:
            return
        self._proc = None
        if proc.poll() is None:
            try:
                assert proc.stdin is not None
                proc.stdin.write("quit\n")
                proc.stdin.close()
            except (OSError, ValueError):
                pass
            try:
                proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        while True:
            try:
                line = self._lines.get(timeout=0.5)
            except queue.Empty:
                break
            if line is None:
                break
            if line.startswith("{"):
                self.final = json.loads(line)
        if proc.stdout is not None:
            proc.stdout.close()  # the reader has seen EOF (or gave up): no pipe left open for the collector

    def __enter__(self) -> EmulatedHand:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


if __name__ == "__main__":
    sys.exit(_main())
