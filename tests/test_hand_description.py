"""The hand description loader: bundled files parse, malformed files are rejected with a one-line message."""

from __future__ import annotations

import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

from dime_cli.errors import ConfigError
from dime_cli.hand import load_hand, parse_hand
from dime_cli.hand.description import BUNDLED_HANDS
from dime_cli.hand.model import HandIndex, compile_spec, scene_spec

DATA = Path(__file__).resolve().parents[1] / "dime_cli" / "hand" / "data"


@pytest.mark.parametrize("name", BUNDLED_HANDS)
def test_every_bundled_hand_parses_and_builds(name: str) -> None:
    desc = load_hand(name)
    assert desc.n_joints == 16 and len(desc.fingers) == 4
    model = compile_spec(scene_spec(desc))
    index = HandIndex(model, desc)
    assert model.nu == 16
    assert np.allclose(model.actuator_ctrlrange[index.motors, 1], desc.torque_limit)
    data = mujoco.MjData(model)
    data.qpos[index.qpos] = desc.home
    mujoco.mj_forward(model, data)
    # The wrist frame is the world frame: its site has identity orientation at the origin.
    assert np.allclose(data.site_xmat[index.wrist_site].reshape(3, 3), np.eye(3), atol=1e-9)
    assert np.allclose(data.site_xpos[index.wrist_site], 0.0)
    tips = index.fingertips(data)
    # Palm up: fingertips of the open hand lie ahead of the wrist (x > 0) and above the palm (z > 0).
    assert np.all(tips[:3, 0] > 0.08) and np.all(tips[:, 2] > 0.0)
    # Right hand: index on -y, ring on +y (y points to the ring finger); mirrored on the left.
    sign = 1 if desc.side == "right" else -1
    assert sign * tips[0, 1] < 0 < sign * tips[2, 1]


def _mutate(pattern: str, replacement: str) -> str:
    text = (DATA / "allegro_right.toml").read_text()
    new, n = re.subn(pattern, replacement, text, count=1, flags=re.M)
    assert n == 1
    return new


@pytest.mark.parametrize(
    ("pattern", "replacement", "message"),
    [
        (r"^torque = \[[^\]]*\]", "torque = [0.3, 0.3]", "field 'limits.torque' must be a list of 16 finite numbers"),
        (r'^side = "right"$', 'side = "up"', "field 'side' must be 'right' or 'left', got 'up'"),
        (r"^kd = \[0\.06", "kd = [-0.06", "field 'gains.kd' must be all >= 0"),
        (r'^tip_body = "ff_tip"$', "tip_body = 3", "field 'fingers[0].tip_body' must be a str, got int"),
        (r"^\[poses\]\nhome = .*$", "[poses]", "missing field 'poses.home'"),
        (r"^wrist_in_palm = .*$", "wrist_in_palm = [1.0, 1.0, 0.0, 0.0]", "field 'wrist.wrist_in_palm' must be a unit"),
    ],
)
def test_malformed_hand_file_names_the_field(pattern: str, replacement: str, message: str) -> None:
    with pytest.raises(ConfigError) as err:
        parse_hand(_mutate(pattern, replacement), source="bad.toml")
    text = str(err.value)
    assert "\n" not in text and text.startswith("bad.toml: ") and message in text


def test_not_toml_and_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"^bad\.toml: not valid TOML"):
        parse_hand("name = ", source="bad.toml")
    with pytest.raises(ConfigError, match="no such hand file"):
        load_hand(tmp_path / "nope.toml")


def test_unknown_joint_is_rejected_when_building(tmp_path: Path) -> None:
    path = tmp_path / "hand.toml"
    path.write_text(_mutate(r'"ffj0"', '"ffj9"'))
    with pytest.raises(ConfigError, match=r"joint 'ffj9' is not in the right_hand model"):
        scene_spec(load_hand(path))
