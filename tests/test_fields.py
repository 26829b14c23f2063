"""``config_options``: the one check of ``--option`` / ``--gait`` settings against a typed config's fields."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest

from dime_cli.errors import ConfigError
from dime_cli.fields import config_options


@dataclass
class Inner:
    lr: float = 1e-3
    """A number."""


@dataclass
class Example:
    steps: int = 10
    scale: float = 1.0
    on: bool = False
    name: str = "a"
    size: tuple[float, float] = (1.0, 2.0)
    widths: tuple[int, ...] = (64, 64)
    weights: list[float] = field(default_factory=list)
    limit: float | None = None
    inner: Inner = field(default_factory=Inner)


def test_values_are_converted_to_the_declared_types() -> None:
    got = config_options(
        "demo",
        Example,
        {
            "steps": 3.0,
            "scale": 2,
            "size": [3, 4],
            "widths": [32],
            "weights": (1, 2.5),
            "limit": 4,
            "inner": {"lr": 1},
        },
    )
    assert got == {
        "steps": 3,
        "scale": 2.0,
        "size": (3.0, 4.0),
        "widths": (32,),
        "weights": [1.0, 2.5],
        "limit": 4.0,
        "inner": Inner(lr=1.0),
    }
    assert type(got["steps"]) is int and type(got["scale"]) is float and type(got["limit"]) is float
    assert config_options("demo", Example, {"limit": None})["limit"] is None
    Example(**got)  # what it returns builds the config


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"step": 3}, r"^demo has no option 'step' \(options: steps, scale, on, name, size, widths, weights, limit, "),
        ({"steps": 2.5}, r"^demo: option 'steps' must be a whole number, got 2\.5$"),
        ({"steps": True}, r"^demo: option 'steps' must be a whole number, got True$"),
        ({"scale": "big"}, r"^demo: option 'scale' must be a number, got 'big'$"),
        ({"on": 1}, r"^demo: option 'on' must be true or false, got 1$"),
        ({"name": 3}, r"^demo: option 'name' must be a string, got 3$"),
        ({"size": [1, 2, 3]}, r"^demo: option 'size' must be 2 numbers, got \[1, 2, 3\]$"),
        ({"widths": 64}, r"^demo: option 'widths' must be a list of whole numbers, got 64$"),
        ({"widths": [64, 0.5]}, r"^demo: option 'widths' must be a list of whole numbers, got \[64, 0\.5\]$"),
        ({"inner": {"rate": 1}}, r"^demo has no option 'inner\.rate' \(options: inner\.lr\)$"),
        ({"limit": "x"}, r"^demo: option 'limit' must be a number or null, got 'x'$"),
        ({"inner": {"lr": "fast"}}, r"^demo: option 'inner\.lr' must be a number, got 'fast'$"),
    ],
)
def test_a_bad_option_is_one_line_naming_it(options: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        config_options("demo", Example, options)
