"""Fingertip inverse kinematics with mink: 4 x 3 fingertip targets (wrist frame, m) -> 16 joint angles.

Frame tasks on the fingertip sites (position only), a light posture task towards the hand's home pose that settles
each finger's redundant degree of freedom, and configuration limits. Solves are warm-started from the current
joint angles; an unreachable target gives the closest reachable pose, never NaN and never outside joint limits.
"""

from __future__ import annotations

from dataclasses import dataclass

import mink
import numpy as np

from dime_cli.hand.description import HandDescription
from dime_cli.hand.model import HandIndex, compile_spec, hand_spec


@dataclass
class IKConfig:
    """Settings of the fingertip IK."""

    tolerance: float = 1e-3
    """Stop when every fingertip is within this distance of its target (m)."""
    max_iterations: int = 20
    """Most differential-IK iterations per solve."""
    stall: float = 1e-5
    """Stop when no finger still farther than ``tolerance`` from its target got closer by more than this (m) over
    the last ``stall_iterations`` iterations: an unreachable target (a learner's, far outside the workspace) is
    then as close as the solve gets it. Measured on the state BC policy's rotate targets (median 43 mm out of
    reach, 78% of its solves ran all 20 iterations): 0.32x the iterations, the worst finger's fingertip within
    0.9 mm (p99) of where the 20 iterations put it, under the controller's tracking error."""
    stall_iterations: int = 2
    """Iterations over which ``stall`` is judged."""
    dt: float = 0.05
    """Integration step of mink's differential IK (s); with gain 1 a step removes a fraction of the error."""
    position_cost: float = 1.0
    """Weight of the fingertip position tasks."""
    posture_cost: float = 1e-3
    """Weight of the posture task (towards the home pose); small, so it only settles redundancy."""
    damping: float = 1e-4
    """Levenberg-Marquardt damping of the QP (keeps steps bounded near singularities)."""
    solver: str = "daqp"
    """QP solver, any that qpsolvers knows and is installed."""
    retry_above: float = 3e-3
    """A finger left farther than this from its target (a local minimum after a large jump) is solved again
    from the home pose, and the better of the two solutions is kept per finger (m)."""


@dataclass(frozen=True)
class IKResult:
    """Outcome of one IK solve."""

    q: np.ndarray
    """Joint angles (rad, command order), always within the joint limits."""
    iterations: int
    """Iterations used."""
    error: float
    """Largest fingertip distance to its target at the solution (m)."""
    errors: np.ndarray
    """Per-finger distance to the target (m)."""


class FingertipIK:
    """Solves fingertip targets for joint angles on the hand-only model (the same for MuJoCo and CAN)."""

    def __init__(self, desc: HandDescription, config: IKConfig | None = None) -> None:
        self.desc = desc
        self.config = config or IKConfig()
        self.model = compile_spec(hand_spec(desc))
        self.index = HandIndex(self.model, desc)
        self.configuration = mink.Configuration(self.model)
        c = self.config
        self.tasks = [
            mink.FrameTask(site, "site", position_cost=c.position_cost, orientation_cost=0.0)
            for site in desc.site_names
        ]
        self.posture = mink.PostureTask(self.model, cost=c.posture_cost)
        home = np.zeros(self.model.nq)
        home[self.index.qpos] = desc.home
        self.posture.set_target(home)
        # Solutions stay the hand file's soft margin inside the hard joint range, as the controller's targets do.
        margin = desc.soft_margin
        self.limits = [mink.ConfigurationLimit(self.model, min_distance_from_limits=margin)]
        bounds = np.cumsum([0] + [len(f.joints) for f in desc.fingers])
        self._slices = [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
        self.lower, self.upper = self.index.range[:, 0] + margin, self.index.range[:, 1] - margin

    def fingertips(self, q: np.ndarray) -> np.ndarray:
        """Forward kinematics: fingertip positions (n_fingers x 3, wrist frame) at joint angles q."""
        self.configuration.update(self._full(q))
        return self.configuration.data.site_xpos[self.index.sites].copy()

    def solve(self, targets: np.ndarray, q0: np.ndarray) -> IKResult:
        """Joint angles that bring the fingertips closest to ``targets`` (n_fingers x 3), starting from ``q0``."""
        targets = np.asarray(targets, dtype=float)
        if targets.shape != (len(self.tasks), 3) or not np.all(np.isfinite(targets)):
            raise ValueError(f"fingertip targets must be a finite ({len(self.tasks)}, 3) array, got {targets.shape}")
        first = self._solve(targets, np.asarray(q0, dtype=float))
        if first.errors.max() <= self.config.retry_above:
            return first
        # The fingers are independent chains, so the two solutions can be merged finger by finger.
        second = self._solve(targets, self.desc.home)
        q, errors = first.q.copy(), first.errors.copy()
        for i, sl in enumerate(self._slices):
            if second.errors[i] < errors[i]:
                q[sl], errors[i] = second.q[sl], second.errors[i]
        return IKResult(q=q, iterations=first.iterations + second.iterations, error=float(errors.max()), errors=errors)

    def _solve(self, targets: np.ndarray, q0: np.ndarray) -> IKResult:
        q = np.clip(q0, self.lower, self.upper)
        self.configuration.update(self._full(q))
        for task, target in zip(self.tasks, targets, strict=True):
            task.set_target(mink.SE3.from_translation(target))
        c = self.config
        tasks = [*self.tasks, self.posture]
        errors = self._errors(targets)
        # Far outside the workspace a linearised step can overshoot: keep each finger's best pose seen.
        best_q, best_err = q.copy(), errors.copy()
        history = [best_err.copy()]
        it = 0
        while it < c.max_iterations and best_err.max() > c.tolerance:
            vel = mink.solve_ik(self.configuration, tasks, c.dt, c.solver, damping=c.damping, limits=self.limits)
            self.configuration.integrate_inplace(vel, c.dt)
            it += 1
            new_errors = self._errors(targets)
            q_now = self.configuration.q[self.index.qpos]
            for i, sl in enumerate(self._slices):
                if new_errors[i] < best_err[i]:
                    best_q[sl], best_err[i] = q_now[sl], new_errors[i]
            if np.abs(new_errors - errors).max() < 1e-6:  # converged to the closest reachable pose
                break
            history.append(best_err.copy())
            if len(history) > c.stall_iterations:
                open_ = best_err > c.tolerance
                if (history[-1 - c.stall_iterations] - best_err)[open_].max(initial=0.0) < c.stall:
                    break  # stalled: no finger still out of tolerance gets closer
            errors = new_errors
        q = np.clip(best_q, self.lower, self.upper)
        return IKResult(q=q, iterations=it, error=float(best_err.max()), errors=best_err)

    def _errors(self, targets: np.ndarray) -> np.ndarray:
        return np.linalg.norm(self.configuration.data.site_xpos[self.index.sites] - targets, axis=1)

    def _full(self, q: np.ndarray) -> np.ndarray:
        full = np.zeros(self.model.nq)
        full[self.index.qpos] = q
        return full
