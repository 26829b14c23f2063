"""The one registry style: entries register beside their implementation, an unknown name lists the known ones."""

from __future__ import annotations

from pathlib import Path

import pytest

from dime_cli.control.backend import BACKENDS
from dime_cli.errors import ConfigError
from dime_cli.learn.policy import POLICIES
from dime_cli.learn.scripted import GAITS
from dime_cli.learn.train import LEARNERS
from dime_cli.registry import Registry
from dime_cli.retarget.base import RETARGETERS
from dime_cli.tasks import TASKS


def test_register_get_and_the_error_that_lists_the_names() -> None:
    things: Registry[type] = Registry("thing")

    @things.register("a")
    class A:
        pass

    things.add("b", int)
    assert things.get("a") is A and things.names() == ["a", "b"] and list(things) == ["a", "b"] and "b" in things
    with pytest.raises(ConfigError, match=r"^unknown thing 'c' \(things: a, b\)$"):
        things.get("c")
    with pytest.raises(ValueError, match="registered twice"):
        things.add("a", float)


def test_the_order_is_the_plugins_order_not_the_import_order() -> None:
    ordered: Registry[object] = Registry("entry", plugins=("dime_cli.rates", "dime_cli.errors"))
    ordered._loaded = True  # the two modules register nothing: add entries as if they had, in the wrong order
    late, early = (
        type("Late", (), {"__module__": "dime_cli.errors"}),
        type("Early", (), {"__module__": "dime_cli.rates"}),
    )
    ordered.add("late", late)
    ordered.add("other", int)
    ordered.add("early", early)
    assert ordered.names() == ["early", "late", "other"]


def test_plugins_are_imported_only_for_a_name_not_yet_known() -> None:
    lazy: Registry[object] = Registry("entry", plugins=("dime_cli.no_such_module",))
    lazy.add("here", 1)
    assert lazy.get("here") == 1  # no import attempted
    with pytest.raises(ModuleNotFoundError):
        lazy.get("elsewhere")


def test_a_plugin_of_a_missing_extra_does_not_hide_the_others(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "dime_test_fine.py").write_text(
        "from tests.test_registry import PARTLY\n@PARTLY.register('here')\nclass Here: pass\n"
    )
    (tmp_path / "dime_test_extra.py").write_text(
        "from dime_cli.learn.extra import require\nrequire('no_such_package_dime')\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    assert PARTLY.get("here").__name__ == "Here" and "here" in PARTLY and PARTLY.names() == ["here"]
    with pytest.raises(
        ConfigError, match=r"^entry 'gone' is not available here \(entrys: here\); others need: no_such"
    ):
        PARTLY.get("gone")
    assert str(PARTLY.unknown("gone", ["also"])).startswith("entry 'gone' is not available here (entrys: here, also);")


PARTLY: Registry[type] = Registry("entry", plugins=("dime_test_extra", "dime_test_fine"))
"""A registry whose first plug-in needs a package that is not installed."""


def test_every_kind_of_choice_is_registered_beside_its_implementation() -> None:
    assert TASKS.names() == ["flip", "spin", "rotate"]
    assert BACKENDS.names() == ["mujoco", "can"]
    assert RETARGETERS.names() == ["planar", "spatial"]
    assert LEARNERS.names() == ["inn", "vinn", "bc", "vbc"]  # the plug-ins' order, whatever was imported first
    assert POLICIES.names() == ["inn", "vinn", "bc", "vbc", "scripted", "hold", "random", "replay"]
    assert GAITS.names() == ["flip", "spin", "rotate"]
    for name, cls in POLICIES.items():
        assert cls.kind == name  # the file's kind is the registered name
    for name, cls in RETARGETERS.items():
        assert cls.name == name
    for name, cls in BACKENDS.items():
        assert cls.__module__.endswith(("mujoco_backend", "can.backend")), name
