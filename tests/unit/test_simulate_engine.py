"""``td.simulate`` takes the engines ``toggledyn run`` takes, by the same declared rule.

For one assembly its default is its own exact engine (the reference); ``engine="auto"``
is what ``toggledyn run`` runs: the compiled engine where it declares it can, else the
exact engine with the reason in the settings.  The compiled run is checked against the
exact one (an independent integration, a position solve at every evaluation).
"""

from __future__ import annotations

import pytest

import toggledyn as td
from toggledyn.errors import ModelError


def test_default_is_exact_and_auto_takes_the_compiled_engine() -> None:
    mech = td.load_model("slider-crank-toggle")
    exact = td.simulate(mech)
    auto = td.simulate(mech, engine="auto")
    assert exact.settings["engine"] == "single-assembly"
    assert auto.settings["engine"] == "tabulated"
    assert auto.settings["recorded_by"] == "table"
    assert auto.status == exact.status == "stop"
    assert abs(auto.t[-1] - exact.t[-1]) <= 1e-8 * exact.t[-1]
    x_a = auto.channels[mech.operations[0].output]
    x_e = exact.channels[mech.operations[0].output]
    assert abs(float(x_a[-1]) - float(x_e[-1])) < 1e-8


def test_rk4_and_lagged_friction_run_on_the_compiled_engine() -> None:
    """RK4 (with the paper's lagged friction) is a stepper of the compiled engine; the
    exact engine keeps its own; adaptive steps with lagged friction stay refused."""
    mech = td.load_model("fourbar-toggle")
    res = td.simulate(mech, engine="auto", integrator=td.RK4(dt=2e-5), friction="lagged",
                      t_end=0.01)
    assert (res.settings["engine"], res.settings["integrator"]) == ("tabulated", "kernel-rk4")
    assert (res.settings["friction"], res.settings["dt"]) == ("lagged", 2e-5)
    assert "tabulated_refused" not in res.settings
    assert "fallback" not in res.settings
    exact = td.simulate(mech, engine="exact", integrator=td.RK4(dt=2e-5), friction="lagged",
                        t_end=0.01)
    assert (exact.settings["engine"], exact.settings["integrator"]) == ("single-assembly",
                                                                        "rk4")
    with pytest.raises(ModelError, match="needs the fixed-step RK4"):
        td.simulate(mech, engine="auto", friction="lagged", t_end=0.01)
    with pytest.raises(ModelError, match="engine must be one of"):
        td.simulate(mech, engine="fast")
