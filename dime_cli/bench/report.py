"""Benchmark reports: named figures, each with a baseline measured in the same run, written to docs/benchmarks.md.

Machines here are noisy, so every figure that has a natural baseline is reported as a ratio against it, both
measured in the same process, one after the other.
"""

from __future__ import annotations

import platform
import re
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np


@dataclass
class Figure:
    """One reported number."""

    name: str
    """What was measured."""
    value: float
    """The measurement."""
    unit: str
    """Its unit (ms, us, x, %, Hz, ...)."""
    baseline: str = ""
    """What it was compared with, when it has a baseline."""
    ratio: float | None = None
    """value / baseline value, measured in the same run."""
    goal: str = ""
    """The goal the issue set, in words, e.g. '< 1 ms'."""
    met: bool | None = None
    """Whether the goal is met (None when there is no goal)."""


@dataclass
class BenchReport:
    """The figures of one benchmark area (sim, teleop, record, can, learn)."""

    area: str
    title: str
    figures: list[Figure] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def add(self, *args: object, **kwargs: object) -> Figure:
        fig = Figure(*args, **kwargs)  # type: ignore[arg-type]
        self.figures.append(fig)
        return fig

    def to_markdown(self) -> str:
        stamp = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
        lines = [
            f"### {self.title}",
            "",
            f"`dime bench {self.area}` on {platform.node() or 'this machine'} "
            f"({platform.processor() or platform.machine()}), {stamp}.",
            "",
            "| figure | value | baseline (same run) | ratio | goal | met |",
            "|---|---|---|---|---|---|",
        ]
        for f in self.figures:
            ratio = "" if f.ratio is None else f"{f.ratio:.3g}x"
            met = "" if f.met is None else ("yes" if f.met else "**no**")
            lines.append(f"| {f.name} | {_fmt(f.value)} {f.unit} | {f.baseline} | {ratio} | {f.goal} | {met} |")
        lines += [""] + [f"- {n}" for n in self.notes]
        return "\n".join(lines).rstrip() + "\n"


def _fmt(x: float) -> str:
    if not np.isfinite(x):
        return str(x)
    return f"{x:.4g}"


def percentile_ms(samples_s: list[float] | np.ndarray, q: float) -> float:
    """Percentile q of samples given in seconds, in milliseconds."""
    return float(np.percentile(np.asarray(samples_s) * 1e3, q))


def update_docs(report: BenchReport, path: Path) -> None:
    """Replace (or append) this area's section of docs/benchmarks.md, leaving the others as they are."""
    begin, end = f"<!-- bench:{report.area} -->", f"<!-- /bench:{report.area} -->"
    block = f"{begin}\n{report.to_markdown()}{end}"
    text = path.read_text() if path.exists() else "# Benchmarks\n\nLatest figures, one section per `dime bench` area.\n"
    pattern = re.compile(re.escape(begin) + r".*?" + re.escape(end), re.S)
    text = pattern.sub(lambda _: block, text) if pattern.search(text) else text.rstrip() + "\n\n" + block + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
