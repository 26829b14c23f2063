"""PPO (Stable-Baselines3) and BCRL (the same PPO, its actor first fitted to the demonstrations by BC).

Each iteration is one ``learn`` call of ``n_envs x episodes_per_env`` whole episodes (the environment's episodes
have a fixed length, so every rollout ends on an episode boundary); after it the run evaluates the mean action on
the held-out seeds, logs, and checkpoints the model (``ppo.zip``), the torch and numpy generators and each
environment's episode counter, which is all ``--resume`` needs to continue bit for bit. PPO's training rollouts
are Stable-Baselines3's own (its ``learn`` steps a vector env in lockstep and keeps the rollout buffer; they stay
there, so the algorithm is SB3's untouched): in this process (``workers`` 1) or in ``workers`` subprocesses
(SubprocVecEnv); the number of environments, not the number of processes, shapes the run, so both give the same
numbers. The evaluations run on the rollout runner (:mod:`dime_cli.rl.sampler`), as DAPG's do.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dime_cli import interrupts
from dime_cli.errors import ConfigError, DimeError
from dime_cli.learn.nets import torch
from dime_cli.learn.runner import make_runner
from dime_cli.rl.env import JointTargetEnv, RLEnvConfig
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


@ALGO_CONFIGS.register("bcrl")
@ALGO_CONFIGS.register("ppo")
@dataclass
class PPOConfig:
    """PPO / BCRL settings; PPO's are Stable-Baselines3's defaults unless said otherwise."""

    n_envs: int = 4
    """Environments sampled in lockstep (SB3 needs a vector env; 4 is its common default in the zoo)."""
    episodes_per_env: int = 2
    """Whole episodes per environment per iteration (n_steps = this x the horizon in steps)."""
    learning_rate: float = 3e-4
    """Adam learning rate (SB3 default)."""
    n_epochs: int = 10
    """Epochs over each rollout (SB3 default)."""
    batch_size: int = 50
    """Minibatch size (SB3 default 64; 50 divides our rollouts of whole 25-step episodes)."""
    gamma: float = 0.995
    """Discount (as DAPG's, hand_dapg 0.995; SB3 default 0.99)."""
    gae_lambda: float = 0.95
    """GAE lambda (SB3 default)."""
    clip_range: float = 0.2
    """PPO clip range (SB3 default)."""
    ent_coef: float = 0.0
    """Entropy bonus (SB3 default)."""
    hidden: tuple[int, ...] = (64, 64)
    """Actor and critic hidden sizes, tanh (SB3 MlpPolicy default)."""
    log_std_init: float = 0.0
    """PPO's initial log standard deviation (SB3 default)."""
    bc_log_std: float = -1.0
    """BCRL: log standard deviation after BC (as DAPG's start)."""
    bc_epochs: int = 300
    """BCRL: BC epochs over the demonstrations (as DAPG's)."""
    bc_batch_size: int = 32
    """BCRL: BC minibatch."""
    bc_lr: float = 1e-3
    """BCRL: BC learning rate."""
    final_log_std: float | None = None
    """A noise schedule instead of a learned log standard deviation: from its start (``bc_log_std`` for BCRL,
    ``log_std_init`` for PPO) linearly to this over ``anneal_steps`` environment steps, then held; PPO does not
    train it. None: SB3's learned log std. For policies whose mean leans on the noise (docs/rl.md, Spin)."""
    anneal_steps: int = 100_000
    """Environment steps over which the log std goes to ``final_log_std``."""

    def __post_init__(self) -> None:
        self.hidden = tuple(self.hidden)
        if self.n_envs < 1 or self.episodes_per_env < 1 or self.batch_size < 2:
            raise ConfigError("ppo: n_envs and episodes_per_env must be >= 1, batch_size >= 2")
        if self.anneal_steps < 1:
            raise ConfigError(f"ppo: anneal_steps must be >= 1, got {self.anneal_steps}")

    def log_std_at(self, env_steps: int, method: str) -> float | None:
        """The scheduled log std for the iteration that starts after ``env_steps`` steps (None: learned)."""
        if self.final_log_std is None:
            return None
        start = self.bc_log_std if method == "bcrl" else self.log_std_init
        f = min(1.0, env_steps / self.anneal_steps)
        return start + (self.final_log_std - start) * f


def _make_env(config: dict[str, Any], base: int) -> JointTargetEnv:
    env = JointTargetEnv(RLEnvConfig(**config))
    env.seed_training(base)
    env.sequence_only = True
    return env


def _vec_env(env_cfg: RLEnvConfig, n: int, seed: int, workers: int) -> Any:
    from dataclasses import asdict

    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    fns: list[Any] = [functools.partial(_make_env, asdict(env_cfg), seed * 100 + i) for i in range(n)]
    return DummyVecEnv(fns) if workers <= 1 else SubprocVecEnv(fns, start_method="spawn")


def sb3_arrays(model: Any) -> dict[str, np.ndarray]:
    """The SB3 actor (policy_net, action_net, log_std) as :class:`~dime_cli.rl.gaussian.GaussianMLP` arrays."""
    layers = [m for m in model.policy.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]
    layers.append(model.policy.action_net)
    out = {}
    for i, layer in enumerate(layers):
        out[f"w{i}"] = layer.weight.detach().numpy().astype(np.float64)
        out[f"b{i}"] = layer.bias.detach().numpy().astype(np.float64)
    out["log_std"] = model.policy.log_std.detach().numpy().astype(np.float64)
    return out


def bc_init(model: Any, obs: np.ndarray, actions: np.ndarray, config: PPOConfig, seed: int) -> float:
    """Fit the SB3 actor's mean to the demonstrations (MSE), then set its log std; returns the final loss."""
    pol = model.policy
    params = list(pol.mlp_extractor.policy_net.parameters()) + list(pol.action_net.parameters())
    opt = torch.optim.Adam(params, lr=config.bc_lr)
    x = torch.as_tensor(obs, dtype=torch.float32)
    y = torch.as_tensor(actions, dtype=torch.float32)
    rng = np.random.default_rng(seed)

    def mean(batch: Any) -> Any:
        return pol.action_net(pol.mlp_extractor.forward_actor(pol.extract_features(batch, pol.pi_features_extractor)))

    for _ in range(config.bc_epochs):
        order = rng.permutation(len(x))
        for i in range(0, len(x), config.bc_batch_size):
            idx = torch.as_tensor(order[i : i + config.bc_batch_size])
            opt.zero_grad()
            loss = ((mean(x[idx]) - y[idx]) ** 2).mean()
            loss.backward()
            opt.step()
    with torch.no_grad():
        pol.log_std.fill_(config.bc_log_std)
        return float(((mean(x) - y) ** 2).mean())


class _Episodes:
    """Collects the episode summaries the environments report at each truncation."""

    def __init__(self) -> None:
        self.items: list[dict[str, Any]] = []

    def callback(self) -> Any:
        from stable_baselines3.common.callbacks import BaseCallback

        sink = self

        class Collect(BaseCallback):
            def _on_step(self) -> bool:
                for info in self.locals["infos"]:
                    if "episode_summary" in info:
                        s = info["episode_summary"]
                        sink.items.append(
                            {"rewards": np.array([s["return"]]), "success": s["success"], "terms": s["terms"]}
                        )
                return True

        return Collect()


@TRAINERS.register("bcrl")
@TRAINERS.register("ppo")
def train_ppo_seed(config: RunConfig, seed: int, folder: Path, resume: bool, progress: Progress | None) -> Path:
    """Train one seed of PPO or BCRL; returns its policy file."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import Logger

    from dime_cli.rl.gaussian import save_policy

    if config.ray_address is not None:
        raise DimeError("--ray-address: PPO and BCRL sample with Stable-Baselines3's vector envs; use --workers")
    algo: PPOConfig = algo_config(config)
    env_cfg = config.env
    horizon = env_cfg.steps
    n_steps = algo.episodes_per_env * horizon
    vec = _vec_env(env_cfg, algo.n_envs, seed, config.workers)
    runner = make_runner(config.workers)  # the evaluations run on the rollout runner
    try:
        ckpt_path, zip_path = folder / "checkpoint.pt", folder / "ppo.zip"
        state = load_checkpoint(ckpt_path) if resume and ckpt_path.is_file() else None
        if state is None:
            model = PPO(
                "MlpPolicy",
                vec,
                learning_rate=algo.learning_rate,
                n_steps=n_steps,
                batch_size=algo.batch_size,
                n_epochs=algo.n_epochs,
                gamma=algo.gamma,
                gae_lambda=algo.gae_lambda,
                clip_range=algo.clip_range,
                ent_coef=algo.ent_coef,
                policy_kwargs={
                    "net_arch": {"pi": list(algo.hidden), "vf": list(algo.hidden)},
                    "log_std_init": algo.log_std_init,
                },
                seed=seed,
                device="cpu",
                verbose=0,
            )
            if config.method == "bcrl":
                from dime_cli.rl.demos import bundled_demos, load_joint_demos

                env = JointTargetEnv(env_cfg)
                d = load_joint_demos(
                    Path(config.data) if config.data else bundled_demos(env_cfg.task), env, limit=config.demos
                )
                env.close()
                bc_init(model, d.obs, d.actions, algo, seed)
            iteration, env_steps, episodes, wall = 0, 0, 0, 0.0
        else:
            model = PPO.load(zip_path, env=vec, device="cpu")
            torch.set_rng_state(state["torch_rng"])
            np.random.set_state(state["numpy_rng"])
            for i, index in enumerate(state["episode_index"]):
                vec.env_method("seed_training", seed * 100 + i, int(index), indices=[i])
            iteration, env_steps, episodes, wall = (state[k] for k in ("iteration", "env_steps", "episodes", "wall"))
        # SB3 would otherwise make an empty log folder in the system's temp dir at every learn() call
        model.set_logger(Logger(folder=None, output_formats=[]))
        log, terms = open_log(folder, runner, config, sb3_arrays(model), iteration if state is not None else None)
        sink = _Episodes()
        callback = sink.callback()
        policy_path = folder / "policy.npz"
        per_iter = n_steps * algo.n_envs
        while env_steps < config.steps:
            interrupts.check()  # a Ctrl-C whose KeyboardInterrupt a finalizer swallowed
            start = wall_clock()
            sink.items.clear()
            scheduled = algo.log_std_at(env_steps, config.method)
            if scheduled is not None:  # set before every iteration, also after a resume's load: only env_steps counts
                with torch.no_grad():
                    model.policy.log_std.requires_grad_(False)
                    model.policy.log_std.fill_(scheduled)
            model.learn(per_iter, callback=callback, reset_num_timesteps=False, progress_bar=False)
            iteration += 1
            env_steps += per_iter
            episodes += len(sink.items)
            arrays = sb3_arrays(model)
            ev: dict[str, float] | None = None
            if iteration % config.eval_every == 0 or env_steps >= config.steps:
                ev = evaluate_arrays(runner, env_cfg, arrays, config.eval_episodes)
            wall += wall_clock() - start
            row = progress_row(iteration, env_steps, episodes, summarize(sink.items), ev, wall, terms)
            log.append(row)
            save_policy(policy_path, arrays, config.to_dict()["env"], config.method)
            model.save(zip_path)
            save_checkpoint(
                ckpt_path,
                {
                    "torch_rng": torch.get_rng_state(),
                    "numpy_rng": np.random.get_state(),
                    # every environment has just reset into its next episode: resume re-runs that reset
                    "episode_index": [int(i) - 1 for i in vec.get_attr("episode_index")],
                    "iteration": iteration,
                    "env_steps": env_steps,
                    "episodes": episodes,
                    "wall": wall,
                },
            )
            if progress is not None:
                progress(seed, env_steps, row)
        if not policy_path.is_file():
            save_policy(policy_path, sb3_arrays(model), config.to_dict()["env"], config.method)
        return policy_path
    finally:
        vec.close()
        runner.close()
