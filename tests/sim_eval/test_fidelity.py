"""The fidelity report: every physical figure of the world inside its stated range."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest

from strawpick.cli import main
from strawpick.sim_eval.fidelity import Figure, markdown, real_time_factors, speed_figure


def test_quick_fidelity_report_passes_every_physical_check(tmp_path: Path, capsys) -> None:
    status = main(["sim", "fidelity", "--quick", "--out", str(tmp_path)])
    printed = capsys.readouterr().out
    lines = [line for line in printed.splitlines() if line.startswith(("ok", "FAIL"))]
    # the real-time factor is a wall-clock figure: printed, never asserted here
    physical = [line for line in lines if "real-time" not in line]
    assert len(physical) == 12 and all(line.startswith("ok") for line in physical), printed
    assert status in (0, 1) and (status == 0) == all(line.startswith("ok") for line in lines)
    report = (tmp_path / "fidelity.md").read_text()
    assert report.count("| yes |") + report.count("| **no** |") == len(lines)
    assert "clear aperture" in report and "damping ratio" in report


def test_the_markdown_marks_a_figure_out_of_range() -> None:
    inside = Figure("a", 1.0, "", 0.5, 1.5, "src")
    outside = Figure("b", 2.0, "", 0.5, 1.5, "src")
    text = markdown([inside, outside], None)
    assert "| a | 1 | 0.5 .. 1.5 | yes | src |" in text
    assert "| b | 2 | 0.5 .. 1.5 | **no** | src |" in text
    assert "matplotlib is not installed" in text


def _scripted_timer(bare: list[float], stepped: list[float]):
    """A timer whose readings make each timed run last the given durations [s], in the order
    real_time_factors times them (bare, then stepped, per repeat)."""
    gaps = itertools.chain.from_iterable(
        (0.0, b, 0.0, s) for b, s in zip(bare, stepped, strict=True)
    )
    clock = itertools.accumulate(gaps)
    return lambda: next(clock)


@pytest.mark.parametrize(
    ("bare", "stepped", "ratio", "passed"),
    [
        # one loaded run of each (the first) must not decide: the best of each run is kept
        ([0.30, 0.10, 0.20], [0.90, 0.125, 0.40], 0.8, True),
        ([0.10, 0.30, 0.10], [0.20, 0.15, 0.50], 0.1 / 0.15, False),
        # either side of the 0.75
        ([0.10, 0.10, 0.10], [0.1 / 0.76, 0.2, 0.2], 0.76, True),
        ([0.10, 0.10, 0.10], [0.2, 0.1 / 0.74, 0.2], 0.74, False),
    ],
)
def test_the_step_cost_check_compares_the_best_of_interleaved_runs(
    bare: list[float], stepped: list[float], ratio: float, passed: bool
) -> None:
    seconds = 0.02
    factors = real_time_factors(seconds, len(bare), timer=_scripted_timer(bare, stepped))
    simulated = int(seconds / 0.004) * 0.004
    assert factors == pytest.approx((simulated / min(bare), simulated / min(stepped)))
    figure = speed_figure(*factors)
    assert figure.value == pytest.approx(ratio)
    assert figure.passed is passed
    assert (figure.lo, figure.hi) == (0.75, 1.5) and "controllers" in figure.name


def test_real_time_factors_rejects_an_empty_measurement() -> None:
    with pytest.raises(ValueError, match="repeats >= 1"):
        real_time_factors(0.1, 0)


def test_a_gust_and_a_shake_move_a_cluster_target_as_a_hanging_berry_would() -> None:
    from strawpick.sim_eval.fidelity import disturbance_response

    r = disturbance_response(0)
    # a 2 m/s gust's drag on a 20-40 mm berry: 1/2 rho C_d A v^2 with A = pi/4 w l
    assert 0.2e-3 < r.gust_force < 2e-3
    assert r.rest_peak < 0.5e-3  # settled: next to nothing moves without a disturbance
    # the gust deflects the target at least as its own pendulum would, and its node moves too,
    # since the gust blows on the whole truss; a few millimetres at most
    assert r.gust_static < r.gust_peak < 10 * r.gust_static
    assert r.gust_peak > 3 * r.rest_peak
    # shaken at 3 Hz, above a 50 mm pedicel's 2 Hz, the berry moves less than the platform:
    # relative to the arm, by the order of the 3 mm amplitude or less
    assert 0.1 * 0.003 < r.shake_peak < 2 * 0.003


def test_the_markdown_lists_the_disturbance_responses() -> None:
    from strawpick.sim_eval.fidelity import DisturbanceResponse

    r = DisturbanceResponse(3, 0.8e-3, 0.2e-3, 0.01e-3, 0.9e-3, 1.7e-3)
    text = markdown([], None, [r])
    assert "## Disturbance response" in text
    assert "| 3 | 0.80 mN | 0.20 mm | 0.01 mm | 0.90 mm | 1.70 mm |" in text
    assert "Disturbance response" not in markdown([], None)
