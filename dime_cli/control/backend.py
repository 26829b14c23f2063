"""The hand backend interface: what the MuJoCo hand and the real Allegro hand over CAN both do.

The controller (``dime_cli.control.controller``) is written against this interface only, so one code path drives
both. A backend owns the control clock: :meth:`HandBackend.wait` returns when the next control period begins
(MuJoCo: after stepping physics through one period; CAN: at the next 300 Hz tick, feedback pumped).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from dime_cli.hand.description import HandDescription


@dataclass(frozen=True)
class JointState:
    """One joint-state sample of the hand."""

    q: np.ndarray
    """Joint positions (rad), command order."""
    dq: np.ndarray
    """Joint velocities (rad/s)."""
    tau: np.ndarray
    """The torques currently applied (N m)."""
    stamp: float
    """Backend time of the sample (s): simulated time for MuJoCo, a monotonic clock for CAN."""


class HandBackend(ABC):
    """A hand that takes joint torques and reports joint states at the control rate."""

    desc: HandDescription
    period: float
    """Control period (s); 1/300 for both backends."""

    @abstractmethod
    def read(self) -> JointState:
        """The latest joint state."""

    @abstractmethod
    def apply(self, torque: np.ndarray) -> None:
        """Command joint torques (N m, command order), held until the next call. Clamped by the backend too."""

    @abstractmethod
    def wait(self) -> None:
        """Advance to the start of the next control period."""

    @abstractmethod
    def stop(self) -> None:
        """Torques off and, where the hand has one, servo off. Idempotent; never raises for a dead link."""

    def __enter__(self) -> HandBackend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
