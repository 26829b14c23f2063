"""The watchdog thread stops the emulated hand (its own process, real frames on the loopback bus) by itself.

No timing windows: every wait has a generous deadline, and what is asserted is the frames a tap on the bus saw
(zero torques, then servo off, and no torque after them) and the invariants of the limits (never before them).
"""

from __future__ import annotations

import re
import threading
import time
from collections.abc import Callable, Iterator

import can
import numpy as np
import pytest

from dime_cli.can import protocol as P
from dime_cli.can.backend import CanConfig, CanHandBackend
from dime_cli.can.device import EmulatedHand
from dime_cli.can.emulator import FAULTS, STOPPING_FAULTS, EmulatorConfig
from dime_cli.can.tcpbus import TcpCanBus
from dime_cli.control.controller import HandController
from dime_cli.errors import ConfigError, SafetyError
from dime_cli.hand.description import HandDescription, load_hand

DEADLINE = 20.0
"""Seconds any wait may take on a loaded machine before the test gives up."""
PATIENT_HAND = EmulatorConfig(comm_timeout=2 * DEADLINE)
"""The emulated hand of every test but the one of its communication timeout (the real hand's 0.5 s without a torque
frame). A test process can stop for that long: full garbage collections late in the suite took up to 0.64 s
(measured with a gc callback over the whole suite, 2026-12-24), and in CI the hand then timed out before the fault
a test injects ("communication timeout" in place of "bus-off"); the watchdog's own clocks count only the time its
thread is awake, so they do not see such a pause."""


@pytest.fixture(scope="module")
def desc() -> HandDescription:
    return load_hand("allegro_right")


class Tap:
    """A node on the bus that keeps every frame it hears, on a thread."""

    def __init__(self, channel: str) -> None:
        self.bus = TcpCanBus(channel)
        self.frames: list[can.Message] = []
        self._running = True
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while self._running:
            try:
                msg = self.bus.recv(timeout=0.05)
            except can.CanError:
                return
            if msg is not None:
                self.frames.append(msg)

    def wait_for(self, pred: Callable[[can.Message], bool], what: str, after: can.Message | None = None) -> can.Message:
        """Drain until a frame matches, after ``after`` (the servo-off frame may still be crossing the bus)."""
        deadline = time.perf_counter() + DEADLINE
        while time.perf_counter() < deadline:
            frames = list(self.frames)
            start = 0 if after is None else frames.index(after) + 1
            for msg in frames[start:]:
                if pred(msg):
                    return msg
            time.sleep(0.01)
        raise AssertionError(f"no {what} frame reached the tap within {DEADLINE:g} s")

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=5)
        self.bus.shutdown()


def is_servo_off(msg: can.Message) -> bool:
    return not msg.is_remote_frame and msg.arbitration_id == P.arbitration_id(P.CMD_SERVO_OFF)


def is_servo_on(msg: can.Message) -> bool:
    return not msg.is_remote_frame and msg.arbitration_id == P.arbitration_id(P.CMD_SERVO_ON)


def is_torque(msg: can.Message) -> bool:
    return not msg.is_remote_frame and P.CMD_TORQUE <= P.split_id(msg.arbitration_id)[0] < P.CMD_TORQUE + 4


class Rig:
    def __init__(self, desc: HandDescription, emulator: EmulatorConfig | None = None, **config: object) -> None:
        self.hand = EmulatedHand(config=emulator or PATIENT_HAND).start()
        self.tap = Tap(self.hand.channel)
        cfg = CanConfig(interface="tcp", channel=self.hand.channel, connect_timeout=DEADLINE)
        for k, v in config.items():
            setattr(cfg, k, v)
        self.backend = CanHandBackend(desc, TcpCanBus(self.hand.channel), cfg)
        self.controller = HandController(desc)

    def run(self, seconds: float) -> None:
        self.controller.set_joint_targets(self.backend.read().q)
        end = time.perf_counter() + seconds
        while time.perf_counter() < end:
            self.controller.step(self.backend)

    def wait_stopped(self) -> None:
        deadline = time.perf_counter() + DEADLINE
        while not self.backend.stopped and time.perf_counter() < deadline:
            time.sleep(0.01)
        assert self.backend.stopped, "the watchdog did not stop the hand"

    def off_sequence(self) -> tuple[can.Message, list[can.Message]]:
        """The servo-off frame, and the four torque frames right before it (the last ones the hand got)."""
        on = self.tap.wait_for(is_servo_on, "servo-on")
        off = self.tap.wait_for(is_servo_off, "servo-off", after=on)  # not the bring-up's servo off
        frames = self.tap.frames
        at = frames.index(off)
        return off, [m for m in frames[:at] if is_torque(m)][-4:]

    def close(self) -> None:
        self.backend.stop("test over")
        self.tap.close()
        self.hand.stop()


@pytest.fixture
def rig(desc: HandDescription) -> Iterator[Callable[..., Rig]]:
    made: list[Rig] = []

    def make(**kwargs: object) -> Rig:
        made.append(Rig(desc, **kwargs))  # type: ignore[arg-type]
        return made[-1]

    yield make
    for r in made:
        r.close()


def assert_zero_then_off_and_nothing_after(r: Rig) -> can.Message:
    off, last_torques = r.off_sequence()
    assert [m.arbitration_id for m in last_torques] == [0x180, 0x184, 0x188, 0x18C]
    assert all(bytes(m.data) == bytes(8) for m in last_torques)  # zero torques, then servo off
    time.sleep(0.2)
    after = r.tap.frames[r.tap.frames.index(off) + 1 :]
    assert not any(is_torque(m) for m in after)  # no torque frame can follow the off frames
    return off


def test_a_stalled_loop_is_stopped_by_the_watchdog_thread(rig: Callable[..., Rig]) -> None:
    r = rig()
    r.backend.start()
    r.run(0.3)
    # The loop stalls: nobody calls the backend any more. Only the watchdog thread can act.
    r.wait_stopped()
    last_apply = r.backend.last_torque_sent  # the backend's own clock: this thread may be descheduled after run()
    off = assert_zero_then_off_and_nothing_after(r)
    assert off.timestamp - last_apply >= r.backend.config.loop_timeout  # never before the limit
    message = r"^CAN hand on tcp 127\.0\.0\.1:\d+: the control loop sent no torques for \d+ ms \(limit 100 ms\); "
    message += "torques off, servo off$"
    assert r.backend.fault is not None and re.match(message, str(r.backend.fault))
    with pytest.raises(SafetyError, match=message):  # the loop learns it at its next call
        r.controller.step(r.backend)


def test_the_stop_path_sends_the_off_frames_before_it_says_stopped(desc: HandDescription) -> None:
    seen: list[tuple[int, bool]] = []

    class Recording(can.BusABC):
        def __init__(self) -> None:
            super().__init__(channel="recording")
            self.backend: CanHandBackend | None = None

        def send(self, msg: can.Message, timeout: float | None = None) -> None:
            assert self.backend is not None
            seen.append((msg.arbitration_id, self.backend.stopped))

        def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
            time.sleep(0.001)
            return None, False

    bus = Recording()
    backend = CanHandBackend(desc, bus, CanConfig(interface="recording", channel="-"))
    bus.backend = backend
    backend.stop("test")
    assert backend.stopped and backend.stop_reason == "test"
    assert seen == [(0x180, False), (0x184, False), (0x188, False), (0x18C, False), (0x104, False), (0x204, False)]
    with pytest.raises(SafetyError, match=r"^the CAN hand is stopped \(test\); no torques are sent$"):
        backend.apply(np.zeros(16))
    assert len(seen) == 6


def test_silenced_feedback_stops_the_hand_with_the_loop_idle(rig: Callable[..., Rig]) -> None:
    r = rig(loop_timeout=60.0)  # only the feedback watchdog can act here
    r.backend.start()
    r.run(0.3)  # the hand holds a torque, then the loop goes idle: nothing polls the backend
    r.hand.inject("silence")
    r.wait_stopped()
    off = assert_zero_then_off_and_nothing_after(r)
    (fault_at, what), *_ = [e for e in r.hand.report()["events"] if e[1].startswith("fault")]
    assert what == "fault silence"
    assert off.timestamp - fault_at >= r.backend.config.feedback_timeout  # never before the limit
    m = re.match(
        r"^CAN hand on tcp 127\.0\.0\.1:\d+: no joint positions from the (.+) finger\(s\) "
        r"for \d+ ms \(limit 50 ms\); torques off, servo off$",
        str(r.backend.fault),
    )
    assert m, str(r.backend.fault)
    # The fingers' last replies arrive a few ms apart, so the check that trips may find only the earliest ones past
    # the limit: the message names those, each once, in finger order.
    fingers = ["index", "middle", "ring", "thumb"]
    named = m.group(1).split(", ")
    assert named and len(set(named)) == len(named) and set(named) <= set(fingers), named
    assert named == sorted(named, key=fingers.index), named


def test_the_hands_communication_timeout_bit_stops_the_run(rig: Callable[..., Rig]) -> None:
    r = rig(emulator=EmulatorConfig(), loop_timeout=60.0)  # the real hand's 0.5 s
    r.backend.start()
    r.run(0.1)  # then no torque frames: the hand times out (0.5 s), sets status bit 3, the poll sees it
    r.wait_stopped()
    assert [what for _, what in r.hand.report()["events"]][-2:] == ["comm timeout", "servo off"]
    assert str(r.backend.fault).endswith(
        "the hand reports a communication timeout (status bit 3): it switched its motors off; torques off, servo off"
    )
    r.off_sequence()


@pytest.mark.parametrize(("version", "scale"), [(0x0301, 800.0), (0x0402, 1200.0)])
def test_known_hardware_versions_pick_their_torque_scale(rig: Callable[..., Rig], version: int, scale: float) -> None:
    r = rig(emulator=EmulatorConfig(hw_version=version, comm_timeout=PATIENT_HAND.comm_timeout))
    r.backend.start()
    assert r.backend.pwm_per_nm == scale


def test_an_unknown_hardware_version_is_refused(rig: Callable[..., Rig]) -> None:
    r = rig(emulator=EmulatorConfig(hw_version=0x0502, comm_timeout=PATIENT_HAND.comm_timeout))
    with pytest.raises(
        ConfigError,
        match=r"^the hand on tcp channel '127\.0\.0\.1:\d+' reports hardware version 0x0502 \(v5\); dime knows the "
        r"v3 and v4 protocols only and will not guess its torque scaling: servos stay off$",
    ):
        r.backend.start()
    assert r.backend.stopped
    r.tap.wait_for(is_servo_off, "servo-off")
    assert not any(m.arbitration_id == P.arbitration_id(P.CMD_SERVO_ON) for m in r.tap.frames)


@pytest.mark.parametrize("fault", FAULTS)
def test_each_fault(rig: Callable[..., Rig], fault: str) -> None:
    r = rig()
    r.backend.start()
    r.run(0.3)
    r.hand.inject(fault)
    if fault in STOPPING_FAULTS:
        # silence: the fingers whose last frame is older than the limit when the watchdog looks (those of the
        # hand's last position cycle can be a few ms younger, so the message may name only the first of them)
        silent = r"no joint positions from the (index|middle|ring|thumb)(, (middle|ring|thumb))* finger\(s\) for \d+ ms"
        reason = {"silence": silent, "bus-off": re.escape("bus-off")}[fault]
        with pytest.raises(SafetyError, match=reason):
            r.run(DEADLINE)
        assert_zero_then_off_and_nothing_after(r)
        return
    r.run(1.5)  # survived: the run goes on
    s = r.backend.status()
    assert s["state"] == "running" and not r.backend.stopped
    if fault == "drop":
        assert s["late_feedback"] > 0  # 30 % of the position frames lost: counted, tolerated
    elif fault == "malformed":
        assert s["malformed"] > 0 and s["unexpected"] > 0 and s["foreign"] > 0
    elif fault == "stuck":
        q = r.backend.read().q[1]
        r.run(0.3)
        assert abs(r.backend.read().q[1] - q) < 0.01  # the seized joint does not move
