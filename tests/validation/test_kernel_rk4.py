"""The compiled engine's fixed-step RK4 and the paper's lagged friction (issue 11: "fixed-step
RK4 with the paper's lagged friction as an option of the same core").

References, each independent of the kernel's stepper:

* the single-assembly engine's own RK4 and lagged scheme (``engine="exact"``: a position solve
  and the exact coefficients at every stage, written in ``dynamics/integrate.py``), on the same
  step grid: the two must agree to the tables' accuracy;
* the classical method's order: the error of the breaker's state at a fixed time against a
  tight adaptive run falls 16-fold per halving of the step;
* the lagged scheme's order: its friction lags one step, so its error against the coupled
  (consistent) scheme falls 2-fold per halving.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import toggledyn as td
from toggledyn.cli import main
from toggledyn.dynamics.coupled import CoupledSettings
from toggledyn.dynamics.engine import simulate_operation
from toggledyn.energy import ledger


def _first_event(res: td.SimulationResult) -> float:
    return min(e.t for e in res.events)


@pytest.mark.parametrize("friction", ["off", "coupled", "lagged"])
@pytest.mark.parametrize("name", ["fourbar-toggle", "slider-crank-toggle"])
def test_the_kernels_rk4_is_the_single_assembly_engines(name: str, friction: str) -> None:
    """Same method, same steps (dt = t_end/2000), another provider: the stop condition's
    instant agrees to 1e-10 s (measured 4e-14 to 1.7e-12 s); on the common step grid (runs
    ending at a step 80 % of the way to the stop) the state and every joint's friction
    energy agree to 1e-8 relative; both close their books to 1e-4 (the RK4 error of the
    default step; the lagged scheme's is its own)."""
    mech = td.load_model(name)
    dt = mech.operations[0].t_end / 2000
    kern = td.simulate(mech, integrator=td.RK4(dt=dt), friction=friction, engine="auto")
    exact = td.simulate(mech, integrator=td.RK4(dt=dt), friction=friction, engine="exact")
    assert (kern.settings["engine"], kern.settings["integrator"]) == ("tabulated", "kernel-rk4")
    assert (exact.settings["engine"], exact.settings["integrator"]) == ("single-assembly",
                                                                        "rk4")
    assert kern.settings["dt"] == dt
    assert kern.settings["friction"] == friction
    assert [e.kind for e in kern.events] == [e.kind for e in exact.events] == ["stop"]
    assert abs(_first_event(kern) - _first_event(exact)) <= 1e-10
    for res in (kern, exact):
        assert ledger(res, mech).residual_rel <= 1e-4
    t_grid = int(0.8 * _first_event(exact) / dt) * dt  # before the stop, on the grid
    a, b = (td.simulate(mech, integrator=td.RK4(dt=dt), friction=friction, engine=e,
                        t_end=t_grid) for e in ("auto", "exact"))
    assert a.t[-1] == pytest.approx(t_grid, rel=1e-12)
    assert b.t[-1] == pytest.approx(t_grid, rel=1e-12)
    assert a.theta[-1] == pytest.approx(b.theta[-1], rel=1e-8, abs=1e-10)
    assert a.omega[-1] == pytest.approx(b.omega[-1], rel=1e-8)
    joints = [k for k in b.channels if k.startswith("friction.") and k.endswith(".energy")]
    assert joints
    for k in joints:
        if friction == "off":
            assert float(a.channels[k][-1]) == float(b.channels[k][-1]) == 0.0
        else:
            assert float(b.channels[k][-1]) > 0, k
            assert float(a.channels[k][-1]) == pytest.approx(float(b.channels[k][-1]),
                                                             rel=1e-8), k


def test_the_lagged_loads_are_recorded_as_the_single_assembly_engine_records_them() -> None:
    """Each recorded sample carries the friction loads its step held: at the compiled run's
    samples inside a step of the common grid, the loads equal the single-assembly engine's
    lag for that step (its sample at the step's start) to 1e-7 relative."""
    mech = td.load_model("fourbar-toggle")
    dt = mech.operations[0].t_end / 2000
    kern = td.simulate(mech, integrator=td.RK4(dt=dt), friction="lagged", engine="auto")
    exact = td.simulate(mech, integrator=td.RK4(dt=dt), friction="lagged", engine="exact")
    te = exact.t
    grid = np.arange(len(te)) * dt
    assert np.allclose(te[:-1], grid[:-1], rtol=0, atol=1e-12)  # the step grid, then the stop
    s = kern.t[(kern.t > 0) & (kern.t < te[-2])]
    off_grid = np.abs(s / dt - np.round(s / dt)) > 1e-6
    s = s[off_grid]
    assert len(s) > 100
    i = np.searchsorted(te, s, side="right") - 1
    names = [k for k in exact.channels if k.startswith("friction.") and k.endswith(".load")]
    assert names
    sel = np.isin(kern.t, s)
    for k in names:
        a, b = kern.channels[k][sel], exact.channels[k][i]
        scale = float(np.max(np.abs(b)))
        assert scale > 0
        assert float(np.max(np.abs(a - b))) <= 1e-7 * scale, k


def test_the_breakers_rk4_is_fourth_order() -> None:
    """Coupled friction, contacts and latches on the compiled RK4: the state at 15 ms
    (before the contacts touch) against a Dormand–Prince run at rtol 1e-12 errs 16 times
    less per halving of the step (measured ratios 20.1, 18.1, 17.0)."""
    mech = td.load_model("vacuum-breaker")
    op = mech.operation("close")
    t_end = 0.015
    ref = simulate_operation(mech, op, settings=CoupledSettings(rtol=1e-12, atol=1e-15),
                             t_end=t_end, engine="tabulated")
    asm = ref.settings["assemblies"]

    def state(r: td.SimulationResult) -> np.ndarray:
        return np.array([r.channels[f"assembly.{a}.{q}"][-1] for q in ("theta", "omega")
                         for a in asm])
    y_ref = state(ref)
    errs = []
    for dt in (7.5e-5, 3.75e-5, 1.875e-5):
        r = td.simulate(mech, "close", integrator=td.RK4(dt=dt), engine="auto", t_end=t_end)
        assert r.settings["integrator"] == "kernel-rk4"
        assert r.t[-1] == pytest.approx(t_end)
        errs.append(float(np.max(np.abs(state(r) - y_ref) / np.maximum(np.abs(y_ref), 1.0))))
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    assert all(12.0 < q < 26.0 for q in ratios), (errs, ratios)


def test_the_breakers_lagged_friction_is_first_order_and_closes_its_books() -> None:
    """The paper's scheme on the whole breaker (it could not run there before): the
    contacts' touch instant converges to the coupled scheme's (a tight Dormand–Prince run)
    at first order in the step (measured error ratios 2.00 per halving; 1.4 µs at
    dt = 10 µs), the books close to 1e-6, and the settings say what ran."""
    mech = td.load_model("vacuum-breaker")
    ref = simulate_operation(mech, mech.operation("close"),
                             settings=CoupledSettings(rtol=1e-11, atol=1e-14),
                             engine="tabulated")

    def touch(r: td.SimulationResult) -> float:
        return next(e.t for e in r.events if e.kind == "touch")
    errs = []
    for dt in (2e-5, 1e-5, 5e-6):
        r = td.simulate(mech, "close", integrator=td.RK4(dt=dt), friction="lagged",
                        engine="auto")
        assert (r.settings["integrator"], r.settings["friction"]) == ("kernel-rk4", "lagged")
        assert ledger(r, mech).residual_rel <= 1e-6
        errs.append(touch(r) - touch(ref))
    assert all(e < 0 for e in errs)  # the lag: friction a step late acts as less friction early
    assert 1.8 < errs[0] / errs[1] < 2.2, errs
    assert 1.8 < errs[1] / errs[2] < 2.2, errs


def test_run_command_steps_the_breaker_with_rk4_and_lagged_friction(
        capsys: pytest.CaptureFixture[str]) -> None:
    """``toggledyn run vacuum-breaker --method rk4 --friction lagged`` runs on the compiled
    engine (it was refused: "adaptive integrator only") and says so; every joint of the
    breaker's drive loses energy to friction."""
    assert main(["run", "vacuum-breaker", "--method", "rk4", "--dt", "10us", "--friction",
                 "lagged", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    s = d["settings"]
    assert (s["engine"], s["integrator"], s["friction"]) == ("tabulated", "kernel-rk4",
                                                             "lagged")
    assert s["dt"] == pytest.approx(1e-5)
    loss = d["friction_loss_J"]
    assert loss["total"] > 0
    assert loss["total"] == pytest.approx(
        sum(v for k, v in loss.items() if k != "total"), rel=1e-12)
    assert 0 <= d["closure_residual_rel"] <= 1e-6


def test_close_command_gives_the_papers_books_with_its_scheme(
        capsys: pytest.CaptureFixture[str]) -> None:
    """``toggledyn close --method rk4 --friction lagged``: the paper's energy books and the
    dynamic margin from the paper's own scheme on the compiled engine; the margin (a
    bracket 0.01 wide in the preload factor) lies within 0.2 percentage points of the
    adaptive coupled scheme's (measured: the same bracket, 4.97 % both)."""
    out = {}
    for extra in ([], ["--method", "rk4", "--dt", "10us", "--friction", "lagged"]):
        assert main(["close", "vacuum-breaker", "--json", *extra]) == 0
        out[bool(extra)] = json.loads(capsys.readouterr().out)
    paper, ref = out[True], out[False]
    assert (paper["settings"]["integrator"], paper["settings"]["friction"]) == ("kernel-rk4",
                                                                              "lagged")
    assert ref["settings"]["integrator"] == "kernel-dopri5"
    assert paper["latched"]
    assert abs(paper["dynamic_margin_pct"] - ref["dynamic_margin_pct"]) <= 0.2
    assert paper["closing_time_s"] == pytest.approx(ref["closing_time_s"], abs=5e-6)


def test_a_study_with_rk4_runs_on_the_kernel_without_recording() -> None:
    """A study's ``method = "rk4"`` takes the kernel's fast path (no fallback label) and
    gives the responses the recorded result gives (to 1e-9 relative)."""
    from toggledyn.design.fast import tabulated_run
    from toggledyn.design.responses import compute_responses

    mech = td.load_model("vacuum-breaker")
    names = ["latched", "closing_time_s", "contact_speed_at_touch_m_s",
             "closing_spring_energy_J"]
    opts = {"method": "rk4", "dt": 1e-5, "friction": "lagged"}
    fast, label = tabulated_run(mech, "close", names, opts)
    assert label == "tabulated"
    assert fast is not None
    full = compute_responses(mech, "close", names, {**opts, "engine": "auto"})
    for n in names:
        assert fast[n] == pytest.approx(full[n], rel=1e-9), n


def test_a_step_too_long_for_the_breaker_is_a_clear_error() -> None:
    """RK4 has no step control: a step far too long for the contacts (2 ms, 25 steps over
    the closing) sends the motion off its tables; with no exact engine that steps RK4 for
    several assemblies the run ends in an error naming the step and the remedy, never in
    a silent result."""
    from toggledyn.errors import ModelError

    mech = td.load_model("vacuum-breaker")
    with pytest.raises(ModelError, match=r"dt = 0\.002 s.*shorten dt, or use the adaptive"):
        td.simulate(mech, "close", integrator=td.RK4(dt=2e-3), friction="lagged",
                    engine="auto")
