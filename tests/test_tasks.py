"""The task scenes: registry, seeded resets, success and drop predicates on crafted states, reward shape."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from dime_cli.errors import ConfigError, DimeError
from dime_cli.loop.core import HandLoop, LoopConfig
from dime_cli.tasks import TASKS, FlipTask, RotateTask, SpinTask, make_task, task_names
from dime_cli.tasks.base import free_joint_qpos, yaw_quat


class HeldTask(HandLoop):
    """A task scene with the hand holding its posture, stepped one control period at a time (no settling)."""

    def __init__(self, task, desc) -> None:
        super().__init__(LoopConfig(settle_s=0.0), task=task, desc=desc)

    def step(self):
        super().step()
        return self.task_status()


def _built(name: str, hand, **options):
    """A built scene; the predicate tests judge single states, so success needs no hold unless asked for."""
    options.setdefault("hold_s", 0.0)
    task = make_task(name, **options)
    model = task.build(hand)
    return task, model, mujoco.MjData(model)


def _set_pose(task, model, data, position, quat) -> None:
    joint = {"cube": "cube_free", "block": "block_free"}[task.object_body]
    data.qpos[free_joint_qpos(model, joint)] = [*position, *quat]
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)


def _flipped_quat(yaw: float = 0.0) -> np.ndarray:
    """Upside down (half a turn about wrist x), then a yaw."""
    flip, out = np.array([0.0, 1.0, 0.0, 0.0]), np.zeros(4)
    mujoco.mju_mulQuat(out, yaw_quat(yaw), flip)
    return out


# ---- registry and options ----


def test_registry_names_every_task() -> None:
    assert task_names() == ["flip", "spin", "rotate", "rotate90", "rotate180"]
    assert dict(TASKS.items()) == {"flip": FlipTask, "spin": SpinTask, "rotate": RotateTask}


def test_make_task_rejects_unknown_names_and_options_with_one_line() -> None:
    with pytest.raises(
        ConfigError, match=r"^unknown task 'juggle' \(tasks: flip, spin, rotate, rotate90, rotate180\)$"
    ):
        make_task("juggle")
    with pytest.raises(ConfigError, match=r"^task 'rotate' has no option 'angle' \(options: time_limit, "):
        make_task("rotate", angle=180)
    with pytest.raises(ConfigError, match=r"^task option 'direction' must be -1, 0 or 1, got 2$"):
        make_task("spin", direction=2)
    with pytest.raises(ConfigError, match=r"^task option 'time_limit' must be > 0 s, got -1.0$"):
        make_task("flip", time_limit=-1)
    with pytest.raises(ConfigError, match=r"^task option 'target_angle_deg' must be finite, got nan$"):
        make_task("rotate", target_angle_deg=float("nan"))
    with pytest.raises(ConfigError, match="task 'rotate': option 'cube_size' must be a number, got 'big'"):
        make_task("rotate", cube_size="big")


def test_a_task_must_be_built_before_use(hand) -> None:
    task = make_task("rotate")
    model = make_task("rotate").build(hand)
    with pytest.raises(DimeError, match=r"^task 'rotate' is not built yet: call build\(desc\) first$"):
        task.reset(mujoco.MjData(model), seed=0)


def test_a_posture_of_the_wrong_length_is_rejected(hand) -> None:
    task, model, data = _built("rotate", hand, posture=(0.1, 0.2))
    with pytest.raises(ConfigError, match=r"^task option 'posture' must be 16 joint angles, got 2$"):
        task.reset(data, seed=0)


# ---- every registered task ----


@pytest.mark.parametrize("name", task_names())
def test_every_task_builds_resets_and_steps_without_nan(name: str, hand) -> None:
    sim = HeldTask(make_task(name), hand)
    task, data = sim.task, sim.data
    state = sim.reset(seed=3).state
    assert np.isclose(np.linalg.norm(state.quat), 1.0)
    assert np.allclose(state.position, data.xpos[task.body_id]) and state.angle == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(data.qpos[task.hand.qpos], task.posture())
    assert data.ncon == 0, "the reset must not start the object inside the hand"
    for _ in range(15):  # 50 ms of the controller holding the posture
        status = sim.step()
    assert np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all()
    assert set(status.rewards) == {"position", "orientation", "success", "dropped", "total"}
    assert all(math.isfinite(v) for v in status.rewards.values())
    assert status.rewards["total"] == pytest.approx(sum(v for k, v in status.rewards.items() if k != "total"))
    assert task.object_position(data).shape == (3,)
    assert status.time == pytest.approx(15 / 300) and not status.timed_out


@pytest.mark.parametrize("name", task_names())
def test_same_seed_repeats_exactly_and_other_seeds_differ(name: str, hand) -> None:
    task, model, data = _built(name, hand)
    task.reset(data, seed=11)
    first = data.qpos.copy()
    mujoco.mj_step(model, data)  # disturb, then reset again
    task.reset(data, seed=11)
    assert np.array_equal(data.qpos, first)
    # A second task instance, built separately, repeats it too.
    other, _, data2 = _built(name, hand)
    other.reset(data2, seed=11)
    assert np.array_equal(data2.qpos, first)
    task.reset(data, seed=12)
    assert not np.array_equal(data.qpos, first)


def test_rotate_reset_stays_within_its_bounds(hand) -> None:
    task, model, data = _built("rotate", hand)
    c = task.config
    seen = []
    for seed in range(25):
        state = task.reset(data, seed)
        offset = state.position[:2] - np.array(c.palm_centre[:2])
        assert np.all(np.abs(offset) <= c.position_noise + 1e-12)
        yaw = 2 * math.atan2(state.quat[3], state.quat[0])
        assert abs(math.degrees(yaw)) <= c.yaw_noise_deg + 1e-9
        # On the palm, never in it; a corner of a turned cube far back may rest on the thumb's base (4 mm higher).
        assert 0 <= state.position[2] - c.cube_size / 2 - c.palm_centre[2] < 0.004
        seen.append(offset)
    assert np.ptp(np.array(seen), axis=0).min() > c.position_noise  # the bounds are actually explored


def test_flip_reset_stays_within_its_bounds(hand) -> None:
    task, model, data = _built("flip", hand)
    c = task.config
    for seed in range(25):
        state = task.reset(data, seed)
        assert abs(state.position[0] - c.start_x) <= c.position_noise[0] + 1e-12
        assert abs(state.position[1]) <= c.position_noise[1] + 1e-12
        assert math.degrees(abs(2 * math.atan2(state.quat[3], state.quat[0]))) <= c.yaw_noise_deg + 1e-9
        assert state.angle < 1e-9  # upright
        assert c.mass_range[0] <= model.body_mass[task.body_id] <= c.mass_range[1]
        assert c.friction_range[0] <= model.geom_friction[task.block_geom, 0] <= c.friction_range[1]


def test_spin_reset_stays_within_its_bounds(hand) -> None:
    task, model, data = _built("spin", hand)
    angles = []
    for seed in range(25):
        task.reset(data, seed)
        angles.append(math.degrees(task.knob_angle(data)))
    c = task.config
    assert max(abs(a) for a in angles) <= c.angle_noise_deg
    assert np.ptp(angles) > c.angle_noise_deg  # both sides are used
    assert c.friction_range[0] <= model.dof_frictionloss[task.hinge_dof] <= c.friction_range[1]
    assert c.damping_range[0] <= model.dof_damping[task.hinge_dof] <= c.damping_range[1]
    assert abs(model.body_pos[task.body_id, 2] - c.knob_position[2]) <= c.height_noise
    goals = []
    for seed in range(25):
        task.reset(data, seed)
        goals.append(math.degrees(task.target_angle()))
    assert max(abs(g - c.target_angle_deg) for g in goals) <= c.target_noise_deg
    assert np.ptp(goals) > c.target_noise_deg  # goals are drawn across the range
    task.reset(data, 3)
    again = math.degrees(task.target_angle())
    task.reset(data, 4)
    assert math.degrees(task.target_angle()) != again
    task.reset(data, 3)
    assert math.degrees(task.target_angle()) == again  # a seed draws its goal again


def test_spin_goal_is_drawn_last_so_a_seed_keeps_its_start(hand) -> None:
    # Drawing the goal after the knob's start, hinge and height leaves those what the seed drew with one goal.
    one, one_model, a = _built("spin", hand, target_noise_deg=0.0)
    drawn, drawn_model, b = _built("spin", hand)
    one.reset(a, seed=11)
    drawn.reset(b, seed=11)
    np.testing.assert_array_equal(a.qpos, b.qpos)
    assert one_model.dof_damping[one.hinge_dof] == drawn_model.dof_damping[drawn.hinge_dof]
    assert one.target_angle() == pytest.approx(math.radians(120.0))
    assert drawn.target_angle() != one.target_angle()


# ---- rotate: the cube at 89 and 91 degrees ----


@pytest.fixture(scope="module")
def rotate_scene(hand):
    return _built("rotate", hand)


def _turn_cube(task, model, data, degrees: float, steps: int = 1) -> object:
    """Turn the cube in ``steps`` increments to ``degrees`` from its reset yaw; returns the last status."""
    start = data.qpos[free_joint_qpos(model, "cube_free")].copy()
    yaw0 = 2 * math.atan2(start[6], start[3])
    status = None
    for k in range(1, steps + 1):
        _set_pose(task, model, data, start[:3], yaw_quat(yaw0 + math.radians(degrees) * k / steps))
        status = task.status(data)
    return status


@pytest.mark.parametrize(("degrees", "solved"), [(89.0, False), (91.0, True), (-89.0, False), (-91.0, False)])
def test_rotate_succeeds_past_90_degrees_counter_clockwise(rotate_scene, degrees: float, solved: bool) -> None:
    task, model, data = rotate_scene
    task.reset(data, seed=5)
    status = _turn_cube(task, model, data, degrees)
    assert math.degrees(status.state.angle) == pytest.approx(degrees, abs=1e-6)  # clockwise counts negative
    assert status.success is solved and not status.dropped


@pytest.mark.parametrize("degrees", [91.0, -91.0])
def test_rotate_direction_zero_counts_either_way(hand, degrees: float) -> None:
    task, model, data = _built("rotate", hand, direction=0)
    task.reset(data, seed=5)
    status = _turn_cube(task, model, data, degrees)
    assert math.degrees(status.state.angle) == pytest.approx(abs(degrees), abs=1e-6) and status.success


def test_rotate_direction_option_counts_one_way_only(hand) -> None:
    task, model, data = _built("rotate", hand, direction=-1)
    task.reset(data, seed=1)
    assert not _turn_cube(task, model, data, 91.0).success
    task.reset(data, seed=1)
    assert _turn_cube(task, model, data, -91.0).success


def test_rotate_180_accumulates_past_the_wrap(hand) -> None:
    task, model, data = _built("rotate", hand, target_angle_deg=180.0)
    task.reset(data, seed=2)
    status = _turn_cube(task, model, data, 179.0, steps=18)
    assert not status.success and math.degrees(status.state.angle) == pytest.approx(179.0)
    task.reset(data, seed=2)
    status = _turn_cube(task, model, data, 181.0, steps=18)  # yaw itself wrapped to -179: still 181 turned
    assert status.success and math.degrees(status.state.angle) == pytest.approx(181.0)
    task.reset(data, seed=2)
    assert math.degrees(_turn_cube(task, model, data, 400.0, steps=40).state.angle) == pytest.approx(400.0)


def test_rotate_and_back_does_not_count(rotate_scene) -> None:
    task, model, data = rotate_scene
    task.reset(data, seed=4)
    _turn_cube(task, model, data, 60.0, steps=6)
    status = _turn_cube(task, model, data, -60.0, steps=6)
    assert status.state.angle == pytest.approx(0.0, abs=1e-9) and not status.success


def test_reset_trackers_restarts_the_clock_and_the_count(rotate_scene) -> None:
    task, model, data = rotate_scene
    task.reset(data, seed=4)
    _turn_cube(task, model, data, 45.0)
    data.time = 2.0
    task.reset_trackers(data)  # e.g. after letting the cube settle
    start = data.qpos[free_joint_qpos(model, "cube_free")].copy()
    assert task.status(data).time == 0.0 and task.status(data).state.angle == pytest.approx(0.0, abs=1e-12)
    yaw = 2 * math.atan2(start[6], start[3])
    _set_pose(task, model, data, start[:3], yaw_quat(yaw + math.radians(50)))
    data.time = 2.5
    status = task.status(data)
    assert math.degrees(status.state.angle) == pytest.approx(50.0) and status.time == pytest.approx(0.5)


def test_success_must_hold_for_hold_s_without_a_break(hand) -> None:
    task, model, data = _built("rotate", hand, hold_s=0.5)
    task.reset(data, seed=5)
    status = _turn_cube(task, model, data, 91.0)
    assert status.holding and not status.success
    data.time += 0.3
    assert task.status(data).holding and not task.status(data).success
    data.time += 0.21
    assert task.status(data).success
    _turn_cube(task, model, data, -2.0)  # back under 90: the hold is broken
    data.time += 1.0
    status = _turn_cube(task, model, data, 2.0)
    assert status.holding and not status.success  # the hold starts again


def test_spin_holds_its_goal_longer_than_the_rest_between_two_strokes(hand) -> None:
    # The knob rests 0.6-0.8 s between two strokes: a knob resting that long at the goal is no success yet.
    task = make_task("spin")
    model = task.build(hand)
    data = mujoco.MjData(model)
    assert task.config.hold_s == 1.0
    task.reset(data, seed=2)
    status = _turn_knob(task, model, data, math.degrees(task.target_angle()))
    assert status.holding and not status.success
    data.time += 0.8
    assert task.status(data).holding and not task.status(data).success
    data.time += 0.21
    assert task.status(data).success


def test_rotate_success_after_the_time_limit_does_not_count(hand) -> None:
    task, model, data = _built("rotate", hand, time_limit=1.0)
    task.reset(data, seed=0)
    data.time = 1.001
    status = _turn_cube(task, model, data, 95.0)
    assert status.timed_out and status.done and not status.success


@pytest.mark.parametrize(("height", "dropped"), [(-0.029, False), (-0.031, True)])
def test_rotate_drop_height(rotate_scene, height: float, dropped: bool) -> None:
    task, model, data = rotate_scene
    task.reset(data, seed=0)
    _set_pose(task, model, data, [0.0, 0.0, height], [1, 0, 0, 0])
    status = task.status(data)
    assert status.dropped is dropped and status.done is dropped


@pytest.mark.parametrize(("distance", "dropped"), [(0.149, False), (0.151, True)])
def test_rotate_drop_radius(rotate_scene, distance: float, dropped: bool) -> None:
    task, model, data = rotate_scene
    task.reset(data, seed=0)
    centre = np.array(task.config.palm_centre)
    _set_pose(task, model, data, centre + [0.0, distance, 0.0], [1, 0, 0, 0])
    assert task.status(data).dropped is dropped


def test_a_dropped_cube_never_counts_as_solved(rotate_scene) -> None:
    task, model, data = rotate_scene
    task.reset(data, seed=0)
    _set_pose(task, model, data, [0.0, 0.0, -0.05], yaw_quat(math.radians(100)))
    status = task.status(data)
    assert status.state.angle > math.radians(90) and status.dropped and not status.success
    assert status.rewards["dropped"] == -task.config.drop_penalty


# ---- flip: 1.9 and 2.1 cm from the palm centre ----


@pytest.fixture(scope="module")
def flip_scene(hand):
    return _built("flip", hand)


def _place_block(task, model, data, distance: float, quat: np.ndarray, direction=(1.0, 0.0)) -> object:
    c = task.config
    offset = distance * np.asarray(direction) / np.linalg.norm(direction)
    position = [c.palm_centre[0] + offset[0], c.palm_centre[1] + offset[1], c.palm_centre[2] + c.block_size[2] / 2]
    _set_pose(task, model, data, position, quat)
    return task.status(data)


@pytest.mark.parametrize(("distance", "solved"), [(0.019, True), (0.021, False)])
@pytest.mark.parametrize("direction", [(1.0, 0.0), (-0.6, 0.8)])
def test_flip_succeeds_within_2cm_of_the_palm_centre(flip_scene, distance, solved, direction) -> None:
    task, model, data = flip_scene
    task.reset(data, seed=0)
    status = _place_block(task, model, data, distance, _flipped_quat(0.3), direction)
    assert task.in_plane_distance(status.state) == pytest.approx(distance)
    assert math.degrees(status.state.angle) == pytest.approx(180.0)
    assert status.success is solved and not status.dropped


def test_flip_needs_the_block_turned_over(flip_scene) -> None:
    task, model, data = flip_scene
    task.reset(data, seed=0)
    assert not _place_block(task, model, data, 0.0, np.array([1.0, 0, 0, 0])).success  # upright
    on_edge = np.array([math.cos(math.radians(65)), math.sin(math.radians(65)), 0, 0])  # tilted 130 degrees
    status = _place_block(task, model, data, 0.0, on_edge)
    assert math.degrees(status.state.angle) == pytest.approx(130.0) and not status.success
    tilted = np.array([math.cos(math.radians(70)), math.sin(math.radians(70)), 0, 0])  # 140 degrees: not flat
    assert not _place_block(task, model, data, 0.0, tilted).success
    flat = np.array([math.cos(math.radians(81)), math.sin(math.radians(81)), 0, 0])  # 162: alignment 0.951
    assert _place_block(task, model, data, 0.0, flat).success


def test_flip_needs_the_block_at_rest(flip_scene) -> None:
    task, model, data = flip_scene
    task.reset(data, seed=0)
    assert _place_block(task, model, data, 0.01, _flipped_quat()).success
    dof = model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "block_free")]
    data.qvel[dof] = 0.2  # sliding at 0.2 m/s
    mujoco.mj_forward(model, data)
    status = task.status(data)
    assert np.linalg.norm(status.state.velocity) == pytest.approx(0.2) and not status.success


def test_flip_drop_rule(flip_scene) -> None:
    task, model, data = flip_scene
    task.reset(data, seed=0)
    _set_pose(task, model, data, [0.05, 0.0, -0.031], _flipped_quat())
    assert task.status(data).dropped
    _set_pose(task, model, data, [0.05, 0.0, -0.029], _flipped_quat())
    assert not task.status(data).dropped


# ---- spin: the knob at 119 and 121 degrees (one goal, 120 degrees; drawn goals below) ----


@pytest.fixture(scope="module")
def spin_scene(hand):
    return _built("spin", hand, target_noise_deg=0.0)


def _turn_knob(task, model, data, degrees: float) -> object:
    data.qpos[task.hinge_qpos] += math.radians(degrees)
    mujoco.mj_forward(model, data)
    return task.status(data)


@pytest.mark.parametrize(
    ("degrees", "solved"),
    [(114.0, False), (116.0, True), (124.0, True), (126.0, False), (-116.0, True), (-126.0, False)],
)
def test_spin_succeeds_within_5_degrees_of_120(spin_scene, degrees: float, solved: bool) -> None:
    # ROBEL's valve turn: the knob has to stop at the goal; overshooting fails too.
    task, model, data = spin_scene
    task.reset(data, seed=7)
    status = _turn_knob(task, model, data, degrees)
    assert math.degrees(status.state.angle) == pytest.approx(abs(degrees))
    assert status.success is solved and not status.dropped


def test_spin_accumulates_whole_turns_and_honours_direction(hand) -> None:
    task, model, data = _built("spin", hand, direction=1, target_noise_deg=0.0)
    task.reset(data, seed=0)
    assert not _turn_knob(task, model, data, -120.0).success
    task.reset(data, seed=0)
    assert _turn_knob(task, model, data, 120.0).success
    status = _turn_knob(task, model, data, 360.0)  # a whole turn more: 480 degrees, far past the goal
    assert math.degrees(status.state.angle) == pytest.approx(480.0) and not status.success


def test_spin_state_carries_the_knob_angle_and_the_turn_to_its_goal(spin_scene) -> None:
    # The knob's entry is the hub plus the vector from the marked prong's goal point to its tip: its length tells
    # the turn still to go, and it is the hub itself (at the knob's height) once the knob is at its goal.
    task, model, data = spin_scene
    r = task.config.prong_length
    for seed in (0, 1):
        task.reset(data, seed)
        hub = data.xpos[task.body_id].copy()
        for turned in (0.0, 30.0, 60.0, 90.0, 120.0):
            arm = task.object_position(data) - hub
            assert arm[2] == pytest.approx(0.0, abs=1e-9)
            chord = 2 * r * math.sin(math.radians(120.0 - turned) / 2)
            assert np.linalg.norm(arm) == pytest.approx(chord, abs=1e-9)
            tip = data.site_xpos[task.marker_site] - hub
            assert math.degrees(math.atan2(tip[1], tip[0])) == pytest.approx(
                math.degrees(task.knob_angle(data)), abs=1e-6
            )
            _turn_knob(task, model, data, 30.0)
        np.testing.assert_allclose(task.object_state(data).position, hub)  # the hub does not move
        np.testing.assert_allclose(arm, 0.0, atol=1e-9)  # at 120 degrees: at the goal


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_spin_judges_and_shows_the_goal_its_reset_drew(hand, seed: int) -> None:
    # Each reset draws its goal; the success band and the state's vector follow it.
    task, model, data = _built("spin", hand)
    task.reset(data, seed)
    goal, r = math.degrees(task.target_angle()), task.config.prong_length
    hub = data.xpos[task.body_id].copy()
    arm = task.object_position(data) - hub
    assert np.linalg.norm(arm) == pytest.approx(2 * r * math.sin(math.radians(goal) / 2), abs=1e-9)
    assert not _turn_knob(task, model, data, goal - 6.0).success
    assert _turn_knob(task, model, data, 6.0).success  # at the drawn goal
    np.testing.assert_allclose(task.object_position(data) - hub, 0.0, atol=1e-9)
    assert not _turn_knob(task, model, data, 6.0).success


def test_spin_goal_options_are_checked() -> None:
    with pytest.raises(ConfigError, match=r"^task option 'target_noise_deg' must be in \[0, target_angle_deg\)"):
        make_task("spin", target_noise_deg=130.0)
    with pytest.raises(ConfigError, match=r"'target_angle_deg' \+ 'target_noise_deg' must be <= 180 degrees"):
        make_task("spin", target_angle_deg=160.0)
    with pytest.raises(ConfigError, match=r"^task option 'tolerance_deg' must be in \(0, target_angle_deg - "):
        make_task("spin", target_angle_deg=30.0, target_noise_deg=26.0)
    assert make_task("spin", target_angle_deg=240.0, target_noise_deg=0.0).config.target_angle_deg == 240.0


# ---- rewards: linear in the distance to the target pose ----


def test_rotate_reward_grows_linearly_towards_the_target(rotate_scene) -> None:
    task, model, data = rotate_scene
    task.reset(data, seed=0)
    r0 = task.status(data).rewards["orientation"]
    r30 = _turn_cube(task, model, data, 30.0).rewards["orientation"]
    task.reset(data, seed=0)
    r60 = _turn_cube(task, model, data, 60.0, steps=2).rewards["orientation"]
    assert r0 == pytest.approx(-task.config.orientation_scale * math.pi / 2)
    assert r0 < r30 < r60 < 0
    assert r60 - r30 == pytest.approx(task.config.orientation_scale * math.radians(30))
    c = task.config
    near = _set_and_reward(task, model, data, np.array(c.palm_centre) + [0.01, 0, c.cube_size / 2])
    far = _set_and_reward(task, model, data, np.array(c.palm_centre) + [0.03, 0, c.cube_size / 2])
    assert near["position"] == pytest.approx(-c.position_scale * 0.01)
    assert far["position"] == pytest.approx(-c.position_scale * 0.03) and far["total"] < near["total"]


def _set_and_reward(task, model, data, position) -> dict[str, float]:
    task.reset(data, seed=0)
    _set_pose(task, model, data, position, [1, 0, 0, 0])
    return task.status(data).rewards


def test_flip_reward_grows_towards_flipped_at_the_palm_centre(flip_scene) -> None:
    task, model, data = flip_scene
    task.reset(data, seed=0)
    far_upright = _place_block(task, model, data, 0.04, np.array([1.0, 0, 0, 0])).rewards
    near_upright = _place_block(task, model, data, 0.01, np.array([1.0, 0, 0, 0])).rewards
    half = np.array([math.cos(math.pi / 4), math.sin(math.pi / 4), 0, 0])  # on its side, 90 degrees
    near_half = _place_block(task, model, data, 0.01, half).rewards
    solved = _place_block(task, model, data, 0.0, _flipped_quat()).rewards
    assert far_upright["total"] < near_upright["total"] < near_half["total"] < solved["total"]
    assert near_upright["position"] - far_upright["position"] == pytest.approx(task.config.position_scale * 0.03)
    assert near_half["orientation"] - near_upright["orientation"] == pytest.approx(math.pi / 2)
    assert solved["success"] == task.config.success_bonus and solved["orientation"] == 0.0


def test_spin_reward_peaks_at_the_goal(spin_scene) -> None:
    task, model, data = spin_scene
    task.reset(data, seed=0)
    rewards = [_turn_knob(task, model, data, 30.0).rewards for _ in range(4)]  # 30, 60, 90, 120 degrees
    totals = [r["total"] for r in rewards]
    assert totals[0] < totals[1] < totals[2] < totals[3]
    assert totals[1] - totals[0] == pytest.approx(math.radians(30))
    assert rewards[3]["success"] == task.config.success_bonus
    past = _turn_knob(task, model, data, 40.0).rewards  # 160 degrees: 40 past the goal costs as 40 short of it
    assert past["success"] == 0.0 and past["orientation"] == pytest.approx(rewards[1]["orientation"] + math.radians(20))


def test_a_variant_is_its_task_with_options() -> None:
    assert make_task("rotate180").config.target_angle_deg == 180.0
    assert make_task("rotate90").name == "rotate" and make_task("rotate90").config.target_angle_deg == 90.0
    assert make_task("rotate180", target_angle_deg=270).config.target_angle_deg == 270  # explicit options win


def test_the_light_name_list_matches_the_registry() -> None:
    from dime_cli import tasknames

    assert list(tasknames.TASKS) == TASKS.names()  # what --help lists is what make_task builds
    assert all(base in TASKS for base, _ in tasknames.VARIANTS.values())


def test_a_smaller_turn_is_judged_on_a_larger_ones_rollouts_and_nothing_else() -> None:
    ninety, half = make_task("rotate", target_angle_deg=90.0), make_task("rotate", target_angle_deg=180.0)
    assert ninety.implied_by(half) and ninety.implied_by(make_task("rotate", target_angle_deg=90.0))
    assert not half.implied_by(ninety)  # a cube turned 90 degrees has not turned 180
    assert not ninety.implied_by(make_task("rotate", target_angle_deg=180.0, friction=0.5))  # other physics
    assert not ninety.implied_by(make_task("rotate", target_angle_deg=180.0, direction=-1))  # the other way
    assert not ninety.implied_by(make_task("rotate", target_angle_deg=180.0, time_limit=30.0))
    assert not make_task("spin").implied_by(make_task("spin", target_angle_deg=150.0))  # a band, not a threshold
    assert not make_task("flip").implied_by(make_task("flip"))
