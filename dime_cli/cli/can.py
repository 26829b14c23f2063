"""``dime can ...``: bring up the real Allegro hand over CAN, or its emulator.

``info`` asks the hand who it is (RTR requests only, servos stay off); ``monitor`` decodes the frames on the bus;
``hold`` runs the full 300 Hz controller holding a pose and reports the loop's health; ``emulate`` runs the
emulated hand. ``dime_cli.can.connect.open_can_backend`` is what ``--backend can`` in teleop and replay calls.
"""

from __future__ import annotations

import contextlib
import json
import math
import time
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import typer
from rich.table import Table
from rich.text import Text

from dime_cli import interrupts
from dime_cli.can import protocol as P
from dime_cli.can.bus import open_bus
from dime_cli.can.defaults import DEFAULT_CHANNELS, DEFAULT_PORT, FAULTS
from dime_cli.can.monitor import BusMonitor, query_hand, watch_bus
from dime_cli.cli import app
from dime_cli.console import live, plural, print_json
from dime_cli.console import stdout as console
from dime_cli.errors import ConfigError
from dime_cli.hand.description import load_hand
from dime_cli.outputs import output_file

if TYPE_CHECKING:
    from dime_cli.can.emulator import AllegroEmulator
    from dime_cli.can.tcpbus import CanHub

can_app = typer.Typer(
    help="The real Allegro hand over CAN: device info, bus monitor, posture hold, emulator.", no_args_is_help=True
)
app.add_typer(can_app, name="can")

INTERFACE_HELP = (
    "Interface: pcan (PCAN-USB), socketcan (Linux can0/vcan0), tcp (a loopback bus served by `dime can emulate`) "
    "or virtual (an emulated hand started for this command, in a process of its own)."
)
CHANNEL_HELP = "Channel: PCAN_USBBUS1 (pcan), can0 (socketcan); default depends on the interface."
HAND_HELP = "Hand file: allegro_right, allegro_left or a path to a .toml hand description."


@contextlib.contextmanager
def _bus(interface: str, channel: str | None, hand: str) -> Iterator[object]:
    """A bus to talk on; for ``virtual``, an emulated hand started in a process of its own, on a loopback bus."""
    from dime_cli.can.device import EmulatedHand

    channel = channel or DEFAULT_CHANNELS.get(interface, "")
    emulator = None
    if interface == "virtual":
        load_hand(hand)  # a bad hand file is reported here, in one line
        emulator = EmulatedHand(hand).start()
        interface, channel = "tcp", emulator.channel
    bus = open_bus(interface, channel)
    try:
        yield bus
    finally:
        bus.shutdown()
        if emulator is not None:
            emulator.stop()


@can_app.command()
def info(
    interface: str = typer.Option("pcan", "--can-interface", "--interface", help=INTERFACE_HELP),
    channel: str | None = typer.Option(None, "--can-channel", "--channel", help=CHANNEL_HELP),
    hand: str = typer.Option("allegro_right", "--hand", help=HAND_HELP + " (used by the virtual emulator)."),
    device_id: int = typer.Option(0, "--device-id", help="The hand's CAN device id (0-3)."),
    timeout: float = typer.Option(0.5, "--timeout", help="Seconds to wait for the answers."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON instead of a table."),
) -> None:
    """Ask the hand for its info, serial, joint angles and temperatures (servos stay off)."""
    with _bus(interface, channel, hand) as bus:
        report = query_hand(bus, device_id, timeout)  # type: ignore[arg-type]
    i = report.info
    fields = {
        "hardware version": f"0x{i.hw_version:04x} (v{i.major})",
        "firmware version": f"0x{i.fw_version:04x}",
        "hand": i.side,
        "serial": report.serial or "(no answer)",
        "palm temperature": f"{i.temperature_c} C",
        "status": f"0x{i.status:02x} " + (", ".join(i.flags) or "servo off"),
    }
    if as_json:
        print_json(
            {
                "hardware_version": i.hw_version,
                "hardware_major": i.major,
                "firmware_version": i.fw_version,
                "hand": i.side,
                "serial": report.serial or None,
                "palm_temperature_c": i.temperature_c,
                "status": i.status,
                "flags": list(i.flags),
                "joint_angles_deg": _nan_list(np.degrees(report.positions)),
                "joint_temperatures_c": _nan_list(report.temperatures),
            }
        )
        return
    table = Table(title=f"Allegro hand on {interface} {channel or DEFAULT_CHANNELS.get(interface, '')}")
    table.add_column("field")
    table.add_column("value")
    for k, v in fields.items():
        table.add_row(k, v)
    for f, name in enumerate(P.FINGERS):
        sl = slice(4 * f, 4 * f + 4)
        angles = " ".join(f"{x:7.2f}" for x in np.degrees(report.positions[sl]))
        temps = " ".join("?" if math.isnan(t) else f"{t:.0f}" for t in report.temperatures[sl])
        table.add_row(f"{name} joints (deg) / temp (C)", f"{angles}  /  {temps}")
    console.print(table)


def _nan_list(x: np.ndarray) -> list[float | None]:
    return [None if math.isnan(v) else round(float(v), 3) for v in x]


@can_app.command()
def monitor(
    interface: str = typer.Option("pcan", "--can-interface", "--interface", help=INTERFACE_HELP),
    channel: str | None = typer.Option(None, "--can-channel", "--channel", help=CHANNEL_HELP),
    seconds: float = typer.Option(
        0.0, "--duration", "--seconds", help="Stop after this many seconds (0: until Ctrl-C)."
    ),
    demo: bool = typer.Option(
        False,
        "--demo",
        help="With --interface virtual: an emulated hand and a controller holding its pose make traffic to watch.",
    ),
    hand: str = typer.Option("allegro_right", "--hand", help=HAND_HELP),
) -> None:
    """Decode every frame on the bus live: identifier, count, rate and latest meaning."""
    mon = BusMonitor()
    loop = None
    channel = channel or DEFAULT_CHANNELS.get(interface, "")
    if demo:
        if interface != "virtual":
            raise ConfigError("--demo: only with --interface virtual (it starts an emulated hand)")
        from dime_cli.loop.hold import demo_hand

        loop, channel = demo_hand(channel, hand)
        interface = "tcp"  # the emulated hand's loopback bus
    elif interface == "virtual":
        raise ConfigError("--interface virtual: add --demo (an emulated hand and a controller make the traffic)")
    bus = open_bus(interface, channel)
    stop_at = time.perf_counter() + seconds if seconds > 0 else math.inf
    try:
        with live(_monitor_table(mon, channel), refresh_per_second=4) as view, interrupts.ends_here():
            watch_bus(
                bus,
                mon,
                lambda: time.perf_counter() >= stop_at,
                loop.step if loop is not None else None,
                lambda: view.update(_monitor_table(mon, channel)),
            )
    finally:
        bus.shutdown()
        if loop is not None:
            loop.close()
    console.print(
        f"{plural(mon.frames, 'frame')}, {plural(len(mon.ids), 'identifier')}, "
        f"{plural(mon.not_allegro, 'frame')} not from an Allegro hand"
    )


def _monitor_table(mon: BusMonitor, channel: str) -> Table:
    table = Table(title=f"CAN frames on {channel}")
    for col in ("id", "count", "rate (Hz)"):
        table.add_column(col, no_wrap=True)
    table.add_column("latest", overflow="fold")
    for ident, count, rate, text in mon.rows():
        table.add_row(ident, str(count), f"{rate:.0f}", text)
    return table


@can_app.command()
def hold(
    interface: str = typer.Option("pcan", "--can-interface", "--interface", help=INTERFACE_HELP),
    channel: str | None = typer.Option(None, "--can-channel", "--channel", help=CHANNEL_HELP),
    hand: str = typer.Option("allegro_right", "--hand", help=HAND_HELP),
    seconds: float = typer.Option(3.0, "--duration", "--seconds", help="How long to hold, in seconds."),
    pose: str = typer.Option("current", "--pose", help="current (hold where the hand is) or home (move there)."),
    dry_run: bool = typer.Option(False, "--dry-run", help="Print the frames instead of sending them."),
    rt_priority: int = typer.Option(
        0,
        "--rt-priority",
        help="SCHED_FIFO priority (1-99) for the control and "
        "receive threads; needs root or an rtprio limit. 0: normal priority.",
    ),
) -> None:
    """Run the 300 Hz PD + gravity-compensation loop holding a pose, then report the loop's health."""
    from dime_cli.loop.hold import hold_pose

    result = hold_pose(interface, channel, hand, seconds, pose, dry_run, rt_priority)
    error, status = result.error, result.status
    table = Table(title=f"held the {pose} pose for {seconds:g} s on {interface}")
    table.add_column("figure")
    table.add_column("value")
    rows = {
        "largest joint error": f"{math.degrees(error):.2f} deg",
        "control period median / p99": f"{status['period_ms_median']:.3f} / {status['period_ms_p99']:.3f} ms",
        "feedback rate": f"{status['feedback_hz']:.0f} Hz per finger",
        "frames sent / received": f"{status['tx']} / {status['rx']}",
        "malformed / unexpected / error frames": (
            f"{status['malformed']} / {status['unexpected']} / {status['error_frames']}"
        ),
        "overruns / late feedback": f"{status['overruns']} / {status['late_feedback']}",
        "stalled joints": ", ".join(status["stalled"]) or "none",
        "real-time priority": "yes" if status["realtime"] else "no",
    }
    for k, v in rows.items():
        table.add_row(k, v)
    console.print(table)


@can_app.command()
def emulate(
    interface: str = typer.Option(
        "tcp",
        "--can-interface",
        "--interface",
        help="tcp (a loopback TCP bus that other dime processes join with --can-interface tcp --can-channel "
        "HOST:PORT) or socketcan (a kernel vcan: sudo ip link add vcan0 type vcan; sudo ip link set vcan0 up).",
    ),
    channel: str | None = typer.Option(
        None,
        "--can-channel",
        "--channel",
        help=f"tcp: 127.0.0.1:PORT to serve (default port {DEFAULT_PORT}; port 0 picks a free one); socketcan: vcan0.",
    ),
    hand: str = typer.Option("allegro_right", "--hand", help=HAND_HELP),
    seconds: float = typer.Option(
        0.0, "--duration", "--seconds", help="Stop after this many seconds (0: until Ctrl-C)."
    ),
    fault: str | None = typer.Option(None, "--fault", help=f"Inject a fault: {', '.join(FAULTS)}."),
    fault_after: float = typer.Option(
        1.0, "--fault-after", help="Seconds after the host switches the servo on that the fault starts (0: at once)."
    ),
    log: Path | None = typer.Option(None, "--log", help="Write the final counters and events to this JSON file."),
) -> None:
    """Run the MuJoCo-backed Allegro hand emulator as a device on a bus until Ctrl-C (or --duration).

    Example: `dime can emulate` in one terminal, then
    `dime teleop --backend can --can-interface tcp --can-channel 127.0.0.1:29540` in another.
    """
    if log is not None:
        output_file(log)  # before the run: a path that cannot be written is refused first
    if interface not in ("tcp", "socketcan"):
        raise ConfigError(f"--can-interface: expected tcp or socketcan, got {interface!r}")
    if fault is not None and fault not in FAULTS:
        raise ConfigError(f"--fault: expected one of {', '.join(FAULTS)}, got {fault!r}")
    from dime_cli.can.device import DeviceOptions, FaultPlan, serve, serve_socketcan
    from dime_cli.can.tcpbus import parse_channel

    plan = FaultPlan(fault, fault_after) if fault is not None else None
    desc = load_hand(hand)
    stop_at = time.perf_counter() + seconds if seconds > 0 else math.inf
    if interface == "socketcan":
        vcan = channel or "vcan0"
        with live(Text("starting the emulated hand ..."), refresh_per_second=4) as view:
            final = serve_socketcan(
                hand,
                vcan,
                plan,
                lambda: time.perf_counter() >= stop_at,
                lambda emu: view.update(_emulator_table(emu, vcan)),
            )
    else:
        host, port = parse_channel(channel or f"127.0.0.1:{DEFAULT_PORT}")
        with live(Text("starting the emulated hand ..."), refresh_per_second=4) as view:

            def ready(served: str) -> None:
                console.print(
                    f"emulated {desc.side} Allegro hand serving tcp {served}: join with "
                    f"--can-interface tcp --can-channel {served}   (Ctrl-C stops)",
                    highlight=False,
                )

            def tick(emu: AllegroEmulator, hub: CanHub) -> None:
                view.update(_emulator_table(emu, hub.channel, hub.nodes))

            final = serve(DeviceOptions(hand, host, port, plan), ready, lambda: time.perf_counter() >= stop_at, tick)
    if final.get("interrupted"):
        interrupts.note()
    if log is not None:
        output_file(log).write_text(json.dumps(final, indent=2, default=str))
        console.print(f"counters and events -> {log}")
        if interrupts.interrupted():
            interrupts.note(str(log))


def _emulator_table(emu: AllegroEmulator, channel: str, nodes: int | None = None) -> Table:
    table = Table(title=f"emulated {emu.desc.side} Allegro hand on {channel}")
    table.add_column("field")
    table.add_column("value")
    if nodes is not None:
        table.add_row("other nodes on the bus", str(max(nodes - 1, 0)))
    faults = [what for _, what in emu.events if what.startswith("fault") or what in ("clear", "comm timeout")]
    table.add_row("faults", faults[-1] if faults else "none")
    table.add_row("servo", "on" if emu.servo_on else "off")
    table.add_row("position broadcast", f"every {emu.period * 1e3:.0f} ms" if emu.period else "off")
    for k, v in emu.counts.items():
        table.add_row(k, str(v))
    q = np.degrees(emu.q)
    for f, name in enumerate(P.FINGERS):
        table.add_row(f"{name} (deg)", " ".join(f"{x:7.2f}" for x in q[4 * f : 4 * f + 4]))
    return table
