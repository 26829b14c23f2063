"""dime bench learn --quick: every figure measured, ratios against the same-run baseline."""

from __future__ import annotations

from dime_cli.bench.learn import run


def test_quick_bench() -> None:
    report = run(quick=True)
    names = [f.name for f in report.figures]
    assert any("1e+04 frames" in n for n in names) and any("1e+05 frames" in n for n in names)
    inn = [f for f in report.figures if f.name.startswith("INN query")]
    assert all(f.value > 0 and f.ratio is not None and f.ratio > 0 for f in inn)
    assert report.area == "learn" and report.to_markdown().startswith("### Learning")
    rollouts = [f for f in report.figures if f.name.startswith("rollouts")]
    assert [f.name.split(",")[1].strip().split()[0] for f in rollouts] == ["1", "2"]
    assert rollouts[0].ratio == 1.0 and all(f.value > 0 and f.unit == "trials/s" for f in rollouts)
    judged = [f for f in report.figures if f.name.startswith("Rotate 90 + 180")]
    assert len(judged) == 1 and judged[0].met is True and judged[0].ratio is not None and judged[0].ratio > 0
    looks = [f for f in report.figures if "robot image" in f.name]
    assert [f.name.split()[0] for f in looks] == ["flip", "flip", "spin", "spin", "rotate", "rotate"]
    assert all(f.value > 0 and f.ratio is not None and 0 < f.ratio < 1 for f in looks)  # both cheaper than full
