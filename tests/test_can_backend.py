"""The CAN hand backend against the emulated hand, over python-can's virtual bus, in real time.

Every test runs a real 300 Hz loop; a listener bus on the same virtual channel sees every frame both sides send,
so what is asserted about the bus is what a real hand would have received.
"""

from __future__ import annotations

import itertools
import re
import signal
import time
from collections.abc import Callable, Iterator

import can
import numpy as np
import pytest
from can.interfaces.virtual import VirtualBus

from dime_cli.can import protocol as P
from dime_cli.can.backend import CanConfig, CanHandBackend
from dime_cli.can.bus import DryRunBus
from dime_cli.can.emulator import AllegroEmulator
from dime_cli.control.controller import HandController
from dime_cli.errors import ConfigError, DimeError, SafetyError
from dime_cli.hand.description import HandDescription, load_hand
from dime_cli.hand.model import HandIndex, compile_spec, hand_spec

_channels = itertools.count()


@pytest.fixture(scope="module")
def desc() -> HandDescription:
    return load_hand("allegro_right")


@pytest.fixture(scope="module")
def joint_range(desc: HandDescription) -> np.ndarray:
    return HandIndex(compile_spec(hand_spec(desc)), desc).range


class Rig:
    """An emulated hand, a backend and a listener on one virtual channel."""

    def __init__(
        self,
        desc: HandDescription,
        joint_range: np.ndarray,
        emu_desc: HandDescription | None = None,
        emulator: bool = True,
        **config: object,
    ) -> None:
        self.channel = f"test-can-{next(_channels)}"
        self.listener = can.Bus(interface="virtual", channel=self.channel)
        self.emu = (
            AllegroEmulator(emu_desc or desc, interface="virtual", channel=self.channel).start() if emulator else None
        )
        # Generous timeouts: on a loaded 2-core machine the emulator thread can stall; fault tests set their own.
        cfg = CanConfig(interface="virtual", channel=self.channel, feedback_timeout=0.5, connect_timeout=1.0)
        for k, v in config.items():
            setattr(cfg, k, v)
        self.backend = CanHandBackend(
            desc, can.Bus(interface="virtual", channel=self.channel), cfg, joint_range=joint_range
        )
        self.controller = HandController(desc)

    def host_frames(self) -> list[can.Message]:
        """Frames the host sent (decodable as commands), in bus order, drained from the listener."""
        out = []
        while (msg := self.listener.recv(timeout=0.0)) is not None:
            try:
                P.decode_command(msg, None)
            except P.MalformedFrame:
                continue
            out.append(msg)
        return out

    def run(self, seconds: float, until: Callable[[], bool] | None = None) -> None:
        end = time.perf_counter() + seconds
        while time.perf_counter() < end and not (until and until()):
            self.controller.step(self.backend)

    def close(self) -> None:
        self.backend.stop()
        self.listener.shutdown()
        if self.emu is not None:
            self.emu.stop()


@pytest.fixture
def rig(desc: HandDescription, joint_range: np.ndarray) -> Iterator[Callable[..., Rig]]:
    made: list[Rig] = []

    def make(**kw: object) -> Rig:
        made.append(Rig(desc, joint_range, **kw))
        return made[-1]

    yield make
    for r in made:
        r.close()


def assert_ends_with_off_frames(frames: list[can.Message]) -> None:
    """The last host frames are: zero torque for all four fingers, then servo off, then broadcast off."""
    tail = [P.decode_command(m, None) for m in frames[-6:]]
    assert tail[:4] == [P.TorqueCommand(f, (0, 0, 0, 0)) for f in range(4)]
    assert tail[4] == P.ServoCommand(False)
    assert tail[5] == P.PeriodCommand(0, 0, 0, None)


# ---- bring-up and the loop ----
def test_start_handshake_order_and_device_info(rig: Callable[..., Rig]) -> None:
    r = rig()
    r.backend.start()
    sent = [P.decode_command(m, None) for m in r.host_frames()]
    assert sent[0] == P.ServoCommand(False)
    assert sent[1] == P.Request(P.RTR_INFO)
    assert sent[2] == P.Request(P.RTR_SERIAL)
    assert sent[3:7] == [P.TorqueCommand(f, (0, 0, 0, 0)) for f in range(4)]
    assert sent[7] == P.PeriodCommand(3, 0, 0, None)
    assert sent[8] == P.ServoCommand(True)
    assert r.backend.info is not None and r.backend.info.side == "right" and r.backend.info.major == 4
    assert r.backend.serial == "EMU0001R"
    assert r.backend.pwm_per_nm == 1200.0
    # the clamp is the tighter of the hand file (0.35 N m -> 420) and Wonik's PWM limit (375) for the index roll
    assert r.backend.pwm_limit[0] == 375 and r.backend.pwm_limit[1] == 675 and r.backend.pwm_limit[12] == 525
    time.sleep(0.02)  # the emulator handles the servo-on frame on its own thread
    assert r.emu is not None and r.emu.servo_on and r.emu.period == pytest.approx(0.003)


def test_controller_drives_the_emulated_hand_to_a_joint_target(rig: Callable[..., Rig], desc: HandDescription) -> None:
    r = rig()
    r.backend.start()
    goal = desc.home.copy()
    goal[[1, 5, 9]] += 0.5
    goal[[2, 13]] += 0.3
    r.controller.set_joint_targets(goal)
    assert r.emu is not None

    def settled() -> bool:
        state = r.backend.read()
        return bool(
            np.abs(state.q - goal).max() < 0.02
            and np.abs(r.emu.q - goal).max() < 0.02  # the simulated joints themselves
            and np.abs(state.dq).max() < 0.2  # settled, and the differentiated velocity is not noise
        )

    r.run(1.0)
    r.run(20.0, until=settled)  # a generous deadline: a loaded machine slows the in-process emulator
    assert settled()
    s = r.backend.status()
    assert s["feedback"] > 0 and s["malformed"] == 0 and s["unexpected"] == 0  # rates: dime bench can


def test_velocity_follows_the_simulated_joints(rig: Callable[..., Rig]) -> None:
    r = rig()
    r.backend.start()
    assert r.emu is not None
    goal = r.backend.read().q.copy()
    goal[[1, 5, 9]] += 0.6
    r.controller.set_joint_targets(goal)
    measured, true = [], []
    for _ in range(8):
        r.run(0.03)
        measured.append(r.backend.read().dq[[1, 5, 9]])
        with r.emu._lock:
            true.append(r.emu.data.qvel[r.emu.index.qvel][[1, 5, 9]].copy())
    measured_, true_ = np.array(measured), np.array(true)
    moving = np.abs(true_) > 0.5
    assert moving.sum() >= 12  # the fingers really moved at up to ~3 rad/s
    rel = np.abs(measured_ - true_)[moving] / np.abs(true_)[moving]
    # Most samples agree in sign and within 15%. Not all: a frame that comes more than 0.1 s after its finger's last
    # one (the in-process emulator stalls on a loaded host) restarts the velocity at 0 by design (receiver.py).
    agree = np.sign(measured_[moving]) == np.sign(true_[moving])
    assert np.median(rel) < 0.15 and agree.mean() >= 0.75, (rel, agree)


def test_controller_reaches_fingertip_targets_through_ik(rig: Callable[..., Rig], desc: HandDescription) -> None:
    r = rig()
    r.backend.start()
    q_goal = desc.home.copy()
    q_goal[[1, 2, 5, 6]] += 0.35
    tips = r.controller.ik.fingertips(q_goal)
    r.controller.set_fingertip_targets(tips, r.backend.read().q)
    r.run(1.5)
    reached = r.controller.ik.fingertips(r.backend.read().q)
    assert np.linalg.norm(reached - tips, axis=1).max() < 0.003


def test_torque_clamp_on_the_wire(rig: Callable[..., Rig]) -> None:
    r = rig()
    r.backend.start()
    r.host_frames()
    r.backend.apply(np.full(16, 10.0))
    sent = [P.decode_command(m, None) for m in r.host_frames()]
    pwm = np.concatenate([c.pwm for c in sent if isinstance(c, P.TorqueCommand)])
    np.testing.assert_array_equal(pwm, r.backend.pwm_limit)
    assert np.all(pwm <= P.PWM_LIMIT) and r.backend.status()["clamped"] == 1


def test_soft_limit_zeroes_torque_that_pushes_further_out(rig: Callable[..., Rig], joint_range: np.ndarray) -> None:
    r = rig()
    r.backend.start()
    r.run(0.1)
    r.backend.rx.q[1] = joint_range[1, 1]  # as if index j1 had just been measured at its hard limit
    r.host_frames()
    tau = np.zeros(16)
    tau[1] = 0.3
    r.backend.apply(tau)
    index = next(P.decode_command(m, None) for m in r.host_frames())
    assert isinstance(index, P.TorqueCommand) and index.finger == 0
    assert index.pwm[1] < 0  # outward torque dropped, the spring pulls back inside
    assert r.backend.status()["soft_limit_hits"] == 1


# ---- stopping: always zero torques, then servo off ----
def test_stop_sends_zero_torques_then_servo_off(rig: Callable[..., Rig]) -> None:
    r = rig()
    r.backend.start()
    r.controller.set_joint_targets(r.backend.read().q + 0.1)
    r.run(0.2)
    r.backend.stop()
    assert_ends_with_off_frames(r.host_frames())
    time.sleep(0.02)
    assert r.emu is not None and not r.emu.servo_on and np.all(r.emu.torque == 0.0)
    r.backend.stop()  # idempotent: nothing more is sent
    assert r.host_frames() == []
    with pytest.raises(SafetyError, match="stopped"):
        r.backend.apply(np.zeros(16))


def test_exception_in_the_loop_turns_the_hand_off(rig: Callable[..., Rig]) -> None:
    r = rig()
    with pytest.raises(RuntimeError, match="camera lost"), r.backend.start():
        r.run(0.1)
        raise RuntimeError("camera lost")
    assert_ends_with_off_frames(r.host_frames())


def test_ctrl_c_turns_the_hand_off(rig: Callable[..., Rig]) -> None:
    # A process started in the background by a non-interactive shell inherits SIGINT as ignored; Ctrl-C at a
    # terminal is what is tested here, so install Python's own handler for the test.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        r = rig()
        with pytest.raises(KeyboardInterrupt), r.backend.start():
            r.run(0.1)
            signal.raise_signal(signal.SIGINT)  # a real SIGINT: Python's handler raises KeyboardInterrupt
            r.run(1.0)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert_ends_with_off_frames(r.host_frames())
    assert r.backend.stop_reason == "stop requested"


def test_non_finite_torque_is_a_fault(rig: Callable[..., Rig]) -> None:
    r = rig()
    r.backend.start()
    tau = np.zeros(16)
    tau[7] = np.nan
    with pytest.raises(SafetyError, match="non-finite torque for ffj3|non-finite torque for mfj3"):
        r.backend.apply(tau)
    assert_ends_with_off_frames(r.host_frames())


# ---- faults ----
def test_bus_silence_raises_safety_error_and_turns_torques_off(rig: Callable[..., Rig]) -> None:
    r = rig(feedback_timeout=0.05)
    r.backend.start()
    r.run(0.2)
    assert r.emu is not None
    r.emu.silence()
    t0 = time.perf_counter()
    with pytest.raises(SafetyError) as err:
        r.run(1.0)
    assert time.perf_counter() - t0 < 0.2
    # the four fingers' frames were microseconds apart (more on a loaded machine): those past the limit are named
    assert re.match(
        r"CAN hand on virtual test-can-\d+: no joint positions from the "
        r"(index|middle|ring|thumb)(, (middle|ring|thumb))* "
        r"finger\(s\) for \d+ ms \(limit 50 ms\); torques off, servo off$",
        str(err.value),
    )
    assert_ends_with_off_frames(r.host_frames())
    time.sleep(0.02)
    assert not r.emu.servo_on  # a silent hand still listens: it got the off frames


def test_one_finger_dropped_is_named(rig: Callable[..., Rig]) -> None:
    r = rig(feedback_timeout=0.05)
    r.backend.start()
    assert r.emu is not None
    r.emu.drop_feedback([2])
    with pytest.raises(SafetyError, match=r"from the ring finger\(s\) for \d+ ms"):
        r.run(1.0)
    assert_ends_with_off_frames(r.host_frames())


def test_intermittent_drops_are_tolerated_and_counted(rig: Callable[..., Rig]) -> None:
    r = rig(feedback_timeout=0.1)
    r.backend.start()
    assert r.emu is not None
    r.emu.drop_feedback(probability=0.15)
    r.run(1.0)
    assert r.emu.counts["dropped"] > 100
    assert r.backend.status()["late_feedback"] > 50
    assert r.backend.status()["state"] == "running"


def test_malformed_frames_are_counted_and_never_acted_on(rig: Callable[..., Rig]) -> None:
    r = rig()
    r.backend.start()
    r.controller.set_joint_targets(r.backend.read().q)
    r.run(0.2)
    before = r.backend.read().q
    assert r.emu is not None
    for _ in range(3):
        r.emu.send_malformed()
        r.run(0.05)
    s = r.backend.status()
    assert s["malformed"] == 3 * 5 and s["foreign"] == 3 and s["unexpected"] == 3
    # 0x7FFF counts would read as 166 degrees: no joint may have jumped
    assert np.abs(r.backend.read().q - before).max() < 0.01
    assert s["state"] == "running"


def test_stuck_joint_is_detected_and_reported(rig: Callable[..., Rig], desc: HandDescription) -> None:
    r = rig()
    r.backend.start()
    stalls: list[list[str]] = []
    r.backend.on_stall = stalls.append
    assert r.emu is not None
    r.emu.stick(1)
    goal = r.backend.read().q.copy()
    goal[1] += 0.6
    goal[5] += 0.6
    r.controller.set_joint_targets(goal)
    r.run(1.5)
    # a generous deadline: a loaded machine slows the in-process emulator
    r.run(20.0, until=lambda: abs(r.backend.read().q[5] - goal[5]) < 0.03 and bool(r.backend.status()["stalled"]))
    s = r.backend.status()
    assert s["stalled"] == ["ffj1"] and stalls == [["ffj1"]]
    q = r.backend.read().q
    assert abs(q[5] - goal[5]) < 0.03 and abs(q[1] - goal[1]) > 0.5  # middle moved, index j1 did not
    assert "stalled: ffj1" in s["last_error"]


def test_bus_off_is_reported(rig: Callable[..., Rig]) -> None:
    r = rig(feedback_timeout=0.06)
    r.backend.start()
    r.run(0.1)
    assert r.emu is not None
    r.emu.bus_off()
    with pytest.raises(SafetyError, match="the bus reported bus-off; torques off, servo off"):
        r.run(1.0)
    s = r.backend.status()
    assert s["bus_off"] and s["error_frames"] == 1 and s["stop_reason"] == "the bus reported bus-off"


class FailingBus(VirtualBus):
    """A virtual bus whose transmitter dies after ``ok`` frames (as a PCAN adapter does on bus-off)."""

    def __init__(self, ok: int, **kw: object) -> None:
        super().__init__(**kw)
        self.ok = ok

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self.ok <= 0:
            raise can.CanOperationError("Bus-off (PCAN_ERROR_BUSOFF)")
        self.ok -= 1
        super().send(msg, timeout)


def test_transmit_failures_stop_the_loop(desc: HandDescription, joint_range: np.ndarray) -> None:
    channel = f"test-can-{next(_channels)}"
    with AllegroEmulator(desc, interface="virtual", channel=channel):
        backend = CanHandBackend(
            desc,
            FailingBus(60, channel=channel),
            CanConfig(interface="virtual", channel=channel, feedback_timeout=0.2),
            joint_range=joint_range,
        )
        backend.start()
        with pytest.raises(SafetyError, match=r"1[2-5] frames in a row could not be sent \(send failed: Bus-off"):
            for _ in range(100):
                backend.apply(np.zeros(16))
                backend.wait()
        assert backend.status()["send_errors"] >= 12 and backend.stopped


def test_target_watchdog_runs_the_hold_hook(rig: Callable[..., Rig]) -> None:
    r = rig(target_timeout=0.1)
    r.backend.start()
    held: list[np.ndarray] = []
    r.backend.on_target_timeout = lambda state: held.append(state.q)
    r.backend.feed_target()
    r.run(0.3)
    assert len(held) == 1 and r.backend.status()["target_timeouts"] == 1
    r.backend.feed_target()
    r.run(0.05)
    assert len(held) == 1


# ---- refusing to start ----
def test_no_hand_on_the_bus(rig: Callable[..., Rig]) -> None:
    r = rig(emulator=False, connect_timeout=0.1)
    with pytest.raises(
        DimeError,
        match=r"^no Allegro hand answered on virtual channel 'test-can-\d+' \(info request "
        r"0x80, device id 0, 0.1 s\): is it powered and the bus at 1 Mbit/s\?$",
    ):
        r.backend.start()
    assert_ends_with_off_frames(r.host_frames())


def test_wrong_hand_side_is_refused(rig: Callable[..., Rig]) -> None:
    r = rig(emu_desc=load_hand("allegro_left"))
    with pytest.raises(
        ConfigError,
        match=r"^allegro_right \(bundled\): hand file is for a right hand, the hand on "
        r"virtual channel 'test-can-\d+' reports left$",
    ):
        r.backend.start()
    assert r.emu is not None and not r.emu.servo_on


def test_hand_fault_status_is_refused(rig: Callable[..., Rig]) -> None:
    r = rig()
    assert r.emu is not None
    r.emu.extra_status = 0b10
    with pytest.raises(SafetyError, match=r"reports a fault \(status 0x02: joint temperature fault\)"):
        r.backend.start()
    assert not r.emu.servo_on


def test_left_hand(joint_range: np.ndarray) -> None:
    left = load_hand("allegro_left")
    r = Rig(left, joint_range, emu_desc=left)
    try:
        r.backend.start()
        assert r.backend.info is not None and r.backend.info.side == "left" and r.backend.serial == "EMU0001L"
        goal = left.home.copy()
        goal[[1, 14]] += 0.4
        r.controller.set_joint_targets(goal)
        r.run(1.0)
        assert np.abs(r.backend.read().q - goal).max() < 0.02
    finally:
        r.close()


# ---- dry run ----
def test_dry_run_prints_frames_and_sends_nothing(desc: HandDescription, joint_range: np.ndarray) -> None:
    channel = f"test-can-{next(_channels)}"
    listener = can.Bus(interface="virtual", channel=channel)
    lines: list[str] = []
    bus = DryRunBus(can.Bus(interface="virtual", channel=channel), sink=lines.append)
    backend = CanHandBackend(
        desc, bus, CanConfig(interface="virtual", channel=channel, dry_run=True), joint_range=joint_range
    )
    controller = HandController(desc)
    with backend.start():
        controller.set_joint_targets(desc.home + 0.1)
        for _ in range(30):
            controller.step(backend)
    assert listener.recv(timeout=0.05) is None  # nothing reached the bus
    listener.shutdown()
    assert len(bus.sent) == len(lines) == 7 + 30 * 4 + 6  # handshake, 30 periods x 4 fingers, off frames
    assert "servo off" in lines[0] and "set period: position 3 ms" in lines[5] and "servo on" in lines[6]
    assert "0x180 [8]" in lines[7] and "torque index: pwm" in lines[7]
    assert lines[-2].endswith("servo off") and "position 0 ms" in lines[-1]
    assert all(line.startswith("dry-run ") for line in lines)
