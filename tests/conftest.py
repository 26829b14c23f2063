"""Shared test set-up: headless rendering, and the third-party recordings of ../shared where present."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("DIME_SHARED") or REPO.parent / "shared")
"""The shared data beside the repo; ``$DIME_SHARED`` points elsewhere (a git worktree one level deeper)."""

os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """The real hand recordings of ../shared (third-party, without a licence, so they cannot ship in the repo)."""
    if not (SHARED / "data" / "hands").is_dir():
        pytest.skip(f"the third-party hand recordings ({SHARED / 'data' / 'hands'}) cannot ship and are absent here")
    return SHARED


@pytest.fixture(scope="session")
def hand():
    from dime_cli.hand import load_hand

    return load_hand("allegro_right")


@pytest.fixture(scope="session")
def local_ray() -> Iterator[str]:
    """One local Ray (2 CPUs) for every Ray test of the session: starting Ray is most of a Ray test's time, and a
    ``RayRunner("local")`` joins the Ray already started. Skips with a reason where ``ray`` is not installed."""
    ray = pytest.importorskip("ray", reason="ray is not installed (the ray extra)")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield "local"
    ray.shutdown()
