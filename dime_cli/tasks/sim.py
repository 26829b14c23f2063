"""What a task scene is made of: :func:`scene_info` describes a scene after a seeded reset (``dime sim --info``).

Running a scene is the stepping core's work (``dime_cli.loop.sim.run_sim``).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import mujoco
import numpy as np

from dime_cli.fields import field_docs
from dime_cli.hand.description import HandDescription
from dime_cli.tasks.base import PALM_CENTRE_SITE, Task


def scene_info(task: Task, desc: HandDescription, seed: int | None = 0) -> dict[str, Any]:
    """A summary of a task scene after a seeded reset: bodies, joints, object bounds, palm centre, rules, options."""
    model = task.build(desc)
    data = mujoco.MjData(model)
    state = task.reset(data, seed)
    joint_types = {0: "free", 1: "ball", 2: "slide", 3: "hinge"}
    bodies = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, i) for i in range(1, model.nbody)]
    joints = [
        (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j), joint_types[int(model.jnt_type[j])])
        for j in range(model.njnt)
    ]
    docs = field_docs(type(task.config))
    options = {f.name: (getattr(task.config, f.name), docs.get(f.name, "")) for f in dataclasses.fields(task.config)}
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, PALM_CENTRE_SITE)
    return {
        "task": task.name,
        "hand": desc.name,
        "bodies": bodies,
        "joints": joints,
        "object": task.object_body,
        "object_bounds": object_bounds(model, data, task.body_id),
        "object_mass": float(model.body_subtreemass[task.body_id]),
        "object_state": state,
        "palm_centre": data.site_xpos[site].copy(),
        "success_rule": task.success_rule,
        "reset_ranges": task.reset_ranges(),
        "observation": _observation_model(),
        "time_limit": task.config.time_limit,
        "options": options,
        "timestep": float(model.opt.timestep),
    }


def object_bounds(model: mujoco.MjModel, data: mujoco.MjData, body: int) -> np.ndarray:
    """Axis-aligned bounds (2 x 3: min, max) in the wrist frame of a body's collision geoms, in their current pose."""
    lo, hi = np.full(3, math.inf), np.full(3, -math.inf)
    for g in np.flatnonzero(model.geom_bodyid == body):
        if model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0:
            continue
        centre, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
        rot = data.geom_xmat[g].reshape(3, 3)
        world_centre = data.geom_xpos[g] + rot @ centre
        world_half = np.abs(rot) @ half
        lo, hi = np.minimum(lo, world_centre - world_half), np.maximum(hi, world_centre + world_half)
    return np.stack([lo, hi])


def _observation_model() -> str:
    """How policies observe the object (``dime eval``, ``dime record``), in words."""
    from dime_cli.tasks.tracker import TrackerConfig

    return f"tracked by default: {TrackerConfig().describe()}; exact with --privileged"
