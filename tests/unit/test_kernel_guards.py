"""The compiled engine's guards: a wall-time watchdog ends a run that takes too long with
a clear error; the step guard ends one that takes too many steps."""

from __future__ import annotations

import pytest

import toggledyn as td
from toggledyn.dynamics.coupled import CoupledSettings
from toggledyn.dynamics.engine import simulate_operation, tables_for
from toggledyn.dynamics.guards import GuardError, Limits


@pytest.fixture(scope="module")
def breaker() -> td.Mechanism:
    return td.load_model("vacuum-breaker")


def test_wall_time_watchdog_ends_a_long_kernel_run(breaker: td.Mechanism) -> None:
    tab = tables_for(breaker, "close")
    p = tab.start(breaker)._replace(rtol=1e-13, atol=1e-16)  # thousands of steps
    free = tab.run(p)
    assert free.status == "t_end"
    cut = tab.run(p, max_wall_s=1e-3)
    assert cut.status == "wall"
    assert cut.t_final < free.t_final
    assert cut.steps < free.steps
    again = tab.run(p, max_wall_s=60.0)  # an unexpired watchdog changes nothing
    assert again.status == "t_end"
    assert again.y_final.tolist() == free.y_final.tolist()


def test_wall_guard_error_names_the_operation_and_the_fix(breaker: td.Mechanism) -> None:
    opt = CoupledSettings(rtol=1e-13, atol=1e-16)
    with pytest.raises(GuardError, match=r"operation 'close'.*max_wall_s.*crank_pivot = "):
        simulate_operation(breaker, breaker.operation("close"), settings=opt,
                           limits=Limits(max_wall_s=1e-3), engine="tabulated")


def test_step_guard_ends_a_run(breaker: td.Mechanism) -> None:
    tab = tables_for(breaker, "close")
    p = tab.start(breaker)._replace(max_steps=50)
    run = tab.run(p)
    assert run.status == "max_steps"
    assert run.steps <= 52
