"""Stop conditions in the compiled kernel against the exact single-assembly engine.

The bundled single-assembly examples end at a stop condition on their coordinate
(slider-crank-toggle: θ = −20° falling; fourbar-toggle: θ = 0° falling).  The compiled
tabulated engine (``engine.simulate_operation``, kernel on the tables, channels recorded
by the exact provider) watches them as kernel conditions; the reference is the exact
single-assembly engine (``td.simulate``, scipy DOP853 with a position solve at every
evaluation) at rtol 1e-12 — a second, independent integration of the same model.

Measured (coupled friction and friction off, kernel rtol 1e-11): stop times agree to
1.5e-10 relative at worst, θ at the stop to 5e-15 rad (the kernel lands on the level),
θ' there to 6.4e-10 relative, θ(t) at the reference's samples to 4.6e-10 rad, mark
times to 1.3e-10 relative; the tolerances below keep a factor ≥ 6 of margin.  A
non-terminal condition logs a mark at every crossing (as the exact engines do), a
velocity-level condition is refused with a sentence, and ``toggledyn run`` declares
the engine that ran.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import toggledyn as td
from toggledyn.cli import main
from toggledyn.dynamics.coupled import CoupledSettings
from toggledyn.dynamics.engine import refusal, simulate_operation, tables_for
from toggledyn.dynamics.trajectory import states_at
from toggledyn.errors import ModelError
from toggledyn.model.elements import StopCondition

T_REL = 1e-8  # stop time, relative
THETA_ABS = 3e-9  # θ(t) at common samples, rad
THETA_STOP = 1e-13  # θ at the stop, rad
OMEGA_REL = 1e-7  # θ' at the stop, relative
KERNEL = CoupledSettings(rtol=1e-11, atol=1e-13, n_out=201)


def _pair(name: str, friction: str, stops: tuple[StopCondition, ...] | None = None
          ) -> tuple[td.SimulationResult, td.SimulationResult]:
    mech = td.load_model(name)
    op = mech.operations[0]
    fast = simulate_operation(mech, op, settings=KERNEL, friction=friction, stops=stops,
                              engine="tabulated")
    ref = td.simulate(mech, op, friction=friction, stops=stops,
                      integrator=td.Adaptive(rtol=1e-12, atol=1e-14, n_out=201))
    return fast, ref


_CACHE: dict[tuple[str, str], tuple[td.SimulationResult, td.SimulationResult]] = {}


def pair(name: str, friction: str) -> tuple[td.SimulationResult, td.SimulationResult]:
    if (name, friction) not in _CACHE:
        _CACHE[name, friction] = _pair(name, friction)
    return _CACHE[name, friction]


@pytest.mark.parametrize("friction", ["coupled", "off"])
@pytest.mark.parametrize("name", ["slider-crank-toggle", "fourbar-toggle"])
def test_kernel_stop_matches_the_exact_engine(name: str, friction: str) -> None:
    """Reference: td.simulate at rtol 1e-12 (exact provider at every evaluation)."""
    fast, ref = pair(name, friction)
    assert fast.settings["engine"] == "tabulated"
    assert "fallback" not in fast.settings
    assert ref.settings["engine"] == "single-assembly"
    assert fast.status == ref.status == "stop"
    assert fast.message == ref.message.replace(f"{ref.t_end:.6g}", f"{fast.t_end:.6g}")
    (ef,), (er,) = ([e for e in r.events if e.kind == "stop"] for r in (fast, ref))
    assert ef.name == er.name == td.load_model(name).operations[0].stops[0].label
    dt = abs(ef.t - er.t) / er.t
    dth = abs(ef.theta - er.theta)
    dom = abs(ef.omega - er.omega) / abs(er.omega)
    print(f"{name} {friction}: stop t rel {dt:.2e}, theta {dth:.2e} rad, omega rel "
          f"{dom:.2e}")
    assert dt <= T_REL
    assert dth <= THETA_STOP
    assert dom <= OMEGA_REL
    assert ef.theta == pytest.approx(fast.theta[-1], abs=1e-15)


@pytest.mark.parametrize("friction", ["coupled", "off"])
@pytest.mark.parametrize("name", ["slider-crank-toggle", "fourbar-toggle"])
def test_theta_of_t_at_common_samples(name: str, friction: str) -> None:
    """Reference: the exact engine's θ at its output samples; the kernel's θ there
    from its own dense output (the Dormand–Prince extension of its steps,
    ``trajectory.states_at``)."""
    mech = td.load_model(name)
    _, ref = pair(name, friction)
    tab = tables_for(mech, mech.operations[0].name, friction=friction)
    p = tab.start(mech)._replace(rtol=KERNEL.rtol, atol=KERNEL.atol)
    run = tab.run(p, record=4096)
    assert run.status == "stop"
    t = ref.t[ref.t < min(run.t_final, ref.t_end)]
    err = float(np.max(np.abs(states_at(tab, run, t)[0] - ref.theta[:len(t)])))
    print(f"{name} {friction}: theta(t) kernel vs exact at {len(t)} samples {err:.2e} rad")
    assert err <= THETA_ABS


def test_non_terminal_conditions_log_marks_at_every_crossing() -> None:
    """Reference: the exact engine's marks for the same conditions (time and name):
    one on the coordinate (θ = 0 falling, through the toggle) and one on a point
    coordinate crossed twice (plunger C at x = 139 mm, either direction: out to the
    toggle at 140 mm and back)."""
    th0 = StopCondition("theta", 0.0, -1, False, "through the toggle")
    x = StopCondition("point.plunger.C.x", 0.139, 0, False, "plunger at 139 mm")
    end = td.load_model("slider-crank-toggle").operations[0].stops[0]
    fast, ref = _pair("slider-crank-toggle", "off", (th0, x, end))
    mf = [(e.name, e.t) for e in fast.events if e.kind == "mark"]
    mr = [(e.name, e.t) for e in ref.events if e.kind == "mark"]
    print("kernel marks", mf, "exact marks", mr)
    assert [n for n, _ in mf] == [n for n, _ in mr]
    assert sorted(n for n, _ in mf) == sorted([th0.name, x.name, x.name])
    for (_, a), (_, b) in zip(mf, mr, strict=True):
        assert a == pytest.approx(b, rel=T_REL)
    assert fast.status == ref.status == "stop"


def test_a_velocity_level_stop_is_refused_with_a_sentence() -> None:
    """Reference: the declared capability — an ω condition is not a tabulated channel:
    refused by name, the auto rule takes the exact engine and says why, the tabulated
    engine refuses to run it."""
    mech = td.load_model("slider-crank-toggle")
    op = mech.operations[0]
    still = (StopCondition("omega", -50.0, -1, True, "fast enough"),)
    why = refusal(mech, op, stops=still)
    assert why is not None
    assert "fast enough" in why
    assert "velocity" in why
    with pytest.raises(ModelError, match="velocity"):
        simulate_operation(mech, op, settings=KERNEL, stops=still, engine="tabulated")
    res = simulate_operation(mech, op, settings=KERNEL, friction="off", stops=still)
    assert res.settings["engine"] == "single-assembly"
    assert res.settings["tabulated_refused"] == why
    spring = (StopCondition("spring.workpiece.force", 1.0, 1, True),)
    assert "spring" in (refusal(mech, op, stops=spring) or "")
    assert refusal(mech, op) is None  # the example's own θ condition is tabulated


def test_run_declares_the_engine(capsys: pytest.CaptureFixture[str]) -> None:
    """Reference: the engine rule of ``toggledyn run`` (docs): auto → tabulated for a
    bundled single-assembly example; --engine exact → the single-assembly engine with
    the exact provider; both stop at the same condition."""
    out = {}
    for engine in ("auto", "exact"):
        assert main(["run", "fourbar-toggle", "--friction", "off", "--engine", engine,
                     "--json"]) == 0
        out[engine] = json.loads(capsys.readouterr().out)
    assert (out["auto"]["settings"]["engine"], out["auto"]["settings"]["provider"]) == (
        "tabulated", "table")
    assert (out["exact"]["settings"]["engine"], out["exact"]["settings"]["provider"]) == (
        "single-assembly", "exact")
    assert out["auto"]["status"] == out["exact"]["status"] == "stop"
    assert math.isclose(out["auto"]["t_end_s"], out["exact"]["t_end_s"], rel_tol=1e-8)


def test_a_run_leaving_the_tables_falls_back_to_the_exact_engine() -> None:
    """Reference: the single-assembly engine's own run of the same operation and
    settings.  A non-Grashof four-bar (a triple rocker: its crank swings ±98° between
    two limit positions) driven by a torsion spring from θ = 0 swings past the
    tables' ±90°: the kernel ends with status ``range`` at the table's edge (a trial
    beyond it shrinks the step, it never loops), the crank cannot turn fully (no
    periodic tables: the branch ends at a limit inside the turn), so the exact engine
    runs it instead and the result says so.  (The bundled four-bar's crank turns
    fully: leaving its tables it runs on periodic ones,
    ``tests/validation/test_periodic_tables.py``.)"""
    from benchmark_module import benchmark_module

    mech = benchmark_module("periodic_tables").turning_fourbar((0.07, 0.07, 0.06, 0.10),
                                                               theta0=0.0, t_end=0.06)
    op = mech.operations[0]
    settings = CoupledSettings(rtol=1e-9, atol=1e-11, n_out=101)
    res = simulate_operation(mech, op, settings=settings, friction="off", t_end=0.06)
    assert res.settings["engine"] == "single-assembly"
    assert "status 'range'" in res.settings["fallback"]
    assert "single-assembly engine ran it" in res.settings["fallback"]
    ref = td.simulate(mech, op, friction="off", t_end=0.06,
                      integrator=td.Adaptive(rtol=1e-9, atol=1e-11, n_out=101))
    assert res.status == ref.status
    np.testing.assert_array_equal(res.theta, ref.theta)
    assert max(res.theta) > math.radians(90.0)  # the motion does leave the tables
