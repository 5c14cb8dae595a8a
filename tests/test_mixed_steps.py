"""Step-size convergence and divergence of mixed-team runs (issue 16, item 3 follow-up, gap 2).

``simulate.run`` re-runs a mixed team at twice the step, as it does any team
(:func:`flatsim.sim.runner.step_warnings`): RK4's error scales as ``dt^4``, so the error of
a run at ``dt`` is about ``|e(2 dt) - e(dt)| / 15``, and a warning is due when that exceeds
``STEP_TOLERANCE`` (1e-4 m or rad). At the shipped ``dt`` = 0.01 s the reported errors of
``mixed`` move by less than 1.1e-8 when the step is halved (docs/SCENARIOS.md), far below it;
at 0.05 s the trailer's decoupling near rest is not resolved at 0.1 s.
"""

from __future__ import annotations

import re

import pytest

from flatsim import scenarios, simulate
from flatsim.sim.closed_loop import DivergenceError
from flatsim.sim.runner import STEP_TOLERANCE, _reported_errors


def _mixed(dt: float) -> scenarios.Scenario:
    m = scenarios.shipped_mapping("mixed")
    m["dt"] = dt
    return scenarios.from_mapping(m)


@pytest.mark.slow
def test_a_coarse_mixed_run_warns_that_it_is_not_step_converged() -> None:
    sc = _mixed(0.05)
    run = simulate.run(sc)
    (line,) = run.metrics["warnings"]
    assert line.startswith("warning: mixed flatness: not step-converged at dt = 0.05 s: ")
    coarse = simulate.run(_mixed(0.1), check_step=False)  # the re-run, by hand
    robots = ["leader", "car1", "trailer1"]
    fine_e = _reported_errors(run.metrics, "flatness", robots)
    coarse_e = _reported_errors(coarse.metrics, "flatness", robots)
    worst = max(abs(coarse_e[k] - fine_e[k]) for k in fine_e) / 15
    assert worst > STEP_TOLERANCE
    assert f"step error about {worst:.2g} >" in line
    assert simulate.run(sc, check_step=False).metrics["warnings"] == []


def test_a_mixed_run_whose_coarse_re_run_diverges_says_so() -> None:
    run = simulate.run(_mixed(0.1))
    assert run.metrics["warnings"] == [
        "warning: mixed flatness: not step-converged: the same run at dt = 0.2 s diverges"]


def test_a_diverging_mixed_run_stops_with_one_line_naming_the_robot() -> None:
    with pytest.raises(DivergenceError) as info:
        simulate.run(_mixed(0.2))
    message = str(info.value)
    assert "\n" not in message
    assert re.fullmatch(r"run diverged: flatness/trailer1 has a (non-finite state|position beyond 1e\+06 m) at "
                        r"t = [0-9.]+ s; likely cause: .*lower dt", message)


@pytest.mark.slow
def test_the_shipped_mixed_run_is_step_converged() -> None:
    run = simulate.run(scenarios.load("mixed"))
    assert run.metrics["warnings"] == []
