"""The DAPG / NPG training loop of one seed: BC start (DAPG), sample, update, evaluate, log, checkpoint."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from dime_cli import interrupts
from dime_cli.learn.nets import torch
from dime_cli.learn.runner import make_runner
from dime_cli.rl.dapg import DAPGConfig, ValueBaseline, behaviour_clone, dapg_update
from dime_cli.rl.demos import bundled_demos, load_joint_demos
from dime_cli.rl.env import ACTION_DIM, episode_seed
from dime_cli.rl.gaussian import GaussianMLP, save_policy
from dime_cli.rl.run import (
    ALGO_CONFIGS,
    TRAINERS,
    Progress,
    RunConfig,
    algo_config,
    evaluate_arrays,
    load_checkpoint,
    open_log,
    progress_row,
    save_checkpoint,
    summarize,
    wall_clock,
)
from dime_cli.rl.sampler import sample

ALGO_CONFIGS.register("npg")(DAPGConfig)
ALGO_CONFIGS.register("dapg")(DAPGConfig)


def dapg_config(config: RunConfig) -> DAPGConfig:
    """The DAPGConfig of a run (``npg``: lambda0 = 0, no BC start)."""
    algo: DAPGConfig = algo_config(config)
    if config.method == "npg":
        algo.lambda0 = 0.0
    return algo


@TRAINERS.register("npg")
@TRAINERS.register("dapg")
def train_dapg_seed(config: RunConfig, seed: int, folder: Path, resume: bool, progress: Progress | None) -> Path:
    """Train one seed of DAPG (or NPG); returns its policy file."""
    algo = dapg_config(config)
    env_cfg = config.env
    horizon = env_cfg.steps
    runner = make_runner(config.workers, config.ray_address)
    try:
        policy = GaussianMLP(env_cfg.obs_dim, ACTION_DIM, algo.hidden, 0.0, seed=seed)
        baseline = ValueBaseline(env_cfg.obs_dim, algo, seed=seed)
        demos = None
        if config.method == "dapg":
            from dime_cli.rl.env import JointTargetEnv

            env = JointTargetEnv(env_cfg)
            d = load_joint_demos(
                Path(config.data) if config.data else bundled_demos(env_cfg.task), env, limit=config.demos
            )
            env.close()
            demos = (d.obs.astype(np.float64), d.actions.astype(np.float64))
        ckpt_path = folder / "checkpoint.pt"
        state: dict[str, Any] | None = load_checkpoint(ckpt_path) if resume and ckpt_path.is_file() else None
        if state is None:
            if demos is not None:
                behaviour_clone(policy, *demos, algo, seed=seed)
            with torch.no_grad():
                policy.log_std.fill_(algo.init_log_std)
            iteration, env_steps, episodes, wall = 0, 0, 0, 0.0
        else:
            policy.load_state_dict(state["policy"])
            baseline.load_state(state["baseline"])
            iteration, env_steps, episodes, wall = (state[k] for k in ("iteration", "env_steps", "episodes", "wall"))
        # row 0 of a new run: the starting policy (BC for DAPG), before any RL step
        log, terms = open_log(folder, runner, config, policy.arrays(), iteration if state is not None else None)
        policy_path = folder / "policy.npz"
        while env_steps < config.steps:
            interrupts.check()  # a Ctrl-C whose KeyboardInterrupt a finalizer swallowed
            start = wall_clock()
            k = iteration
            jobs = [
                env_cfg.job(episode_seed(seed, episodes + i), (seed * 7919 + episodes + i) % 2**32)
                for i in range(algo.episodes_per_iter)
            ]
            batch = sample(runner, env_cfg, policy.arrays(), jobs)
            rng = np.random.default_rng([seed, k])
            dapg_update(policy, baseline, batch, demos, k, algo, horizon, rng)
            iteration += 1
            episodes += len(batch)
            env_steps += sum(len(e["rewards"]) for e in batch)
            ev: dict[str, float] | None = None
            if iteration % config.eval_every == 0 or env_steps >= config.steps:
                ev = evaluate_arrays(runner, env_cfg, policy.arrays(), config.eval_episodes)
            wall += wall_clock() - start
            row = progress_row(iteration, env_steps, episodes, summarize(batch), ev, wall, terms)
            log.append(row)
            save_policy(policy_path, policy.arrays(), _env_dict(config), config.method)
            save_checkpoint(
                folder / "checkpoint.pt",
                {
                    "policy": policy.state_dict(),
                    "baseline": baseline.state(),
                    "iteration": iteration,
                    "env_steps": env_steps,
                    "episodes": episodes,
                    "wall": wall,
                },
            )
            if progress is not None:
                progress(seed, env_steps, row)
        if not policy_path.is_file():
            save_policy(policy_path, policy.arrays(), _env_dict(config), config.method)
        return policy_path
    finally:
        runner.close()


def _env_dict(config: RunConfig) -> dict[str, Any]:
    return config.to_dict()["env"]
