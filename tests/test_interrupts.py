"""Ctrl-C: a KeyboardInterrupt that Python swallows (raised inside a finalizer) still stops the long loops."""

from __future__ import annotations

import gc
import signal
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from dime_cli import interrupts

DEMOS = Path(__file__).resolve().parents[1] / "dime_cli" / "learn" / "data" / "flip"


class _CtrlCInAFinalizer:
    """The SIGINT handler runs while this object is finalized: Python prints "Exception ignored in" and goes on."""

    def __del__(self) -> None:
        interrupts._on_sigint(signal.SIGINT, None)


@pytest.fixture(autouse=True)
def swallowed(monkeypatch: pytest.MonkeyPatch) -> Iterator[list[type]]:
    """The exceptions Python ignored (its unraisable hook), instead of pytest's warning about them."""
    seen: list[type] = []
    monkeypatch.setattr(sys, "unraisablehook", lambda u: seen.append(u.exc_type))
    interrupts.reset()
    yield seen
    interrupts.reset()


def _lose_an_interrupt() -> None:
    _CtrlCInAFinalizer()  # dropped at once: its __del__ raises KeyboardInterrupt, which Python ignores
    gc.collect()


def test_an_interrupt_raised_in_a_finalizer_is_lost_but_check_raises_it(swallowed: list[type]) -> None:
    _lose_an_interrupt()  # no KeyboardInterrupt reaches this frame
    assert swallowed == [KeyboardInterrupt] and interrupts.interrupted()
    with pytest.raises(KeyboardInterrupt):
        interrupts.check()
    interrupts.check()  # raised once


def test_a_handled_interrupt_is_not_raised_again() -> None:
    _lose_an_interrupt()
    interrupts.note("what was kept")  # a handler caught it and kept its work
    interrupts.check()
    assert interrupts.interrupted() and interrupts.summary() == "kept what was kept"


def test_training_stops_at_the_next_epoch_after_a_lost_interrupt(swallowed: list[type]) -> None:
    from dime_cli.learn.dataset import load_demonstrations
    from dime_cli.learn.train import train_policy

    demos = load_demonstrations(DEMOS, "flip").first(2)
    epochs: list[int] = []

    def progress(epoch: int, loss: float) -> None:
        epochs.append(epoch)
        if epoch == 2:
            _lose_an_interrupt()

    with pytest.raises(KeyboardInterrupt):
        train_policy("bc", demos, {"epochs": 1000}, progress)
    assert swallowed == [KeyboardInterrupt] and epochs == [0, 1, 2]  # stopped after the epoch, not 1000 epochs
