"""Reinforcement learning in simulation (the paper's Fig. 5): PPO, BCRL (PPO from a BC start) and DAPG.

``env`` is the learners' environment (joint targets at 10 Hz, fixed horizon), ``demos`` turns recorded episodes
into that space, ``gaussian`` the Gaussian MLP policy, ``npg`` conjugate gradient and the natural-gradient step,
``dapg`` the augmented update, ``sampler`` samples episodes on the rollout runner (``dime_cli.learn.runner``:
serially, in processes or on Ray), ``arrays`` the numpy policy the runner runs, ``ppo`` wraps
Stable-Baselines3, ``run`` writes CSVs, checkpoints and resumes, ``curves`` draws Fig. 5 and ``bench`` times it.
Why the action space is joint targets: docs/rl.md.
"""

KIND = "rl"
"""Policy-file kind of every RL policy; here, where reading it needs none of the ``learn`` extra's packages (the
package's modules import gymnasium or torch), so ``dime eval`` tells an RL file from another on a core install."""
