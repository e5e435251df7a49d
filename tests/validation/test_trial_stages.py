"""Trial stages of the adaptive integrator never abort a run (issue 11).

An embedded Runge–Kutta step evaluates the right-hand side at trial states the motion
may never reach; before the guards of :mod:`toggledyn.dynamics.guards` a model failure
there (friction self-locking, an impossible assembly) aborted the run at coordinates
off the motion.  These tests run, at default settings:

* an equal-link knee-lever press with pin and guide friction driven over centre onto a
  hard stop, at μ = 0.001 and μ = 0.1: it must come to rest on the stop with closed
  books, and the books are re-done here from the result's body and spring channels
  with the model's own masses and stiffnesses (not from the code's summary);
* random linkages from ``benchmarks/random_friction_linkages.py`` whose trial stages
  failed (``rejected_trial_stages > 0``; each aborted before commit 0546138);
* :class:`~toggledyn.dynamics.guards.GuardedRhs` itself on a damped oscillator whose
  right-hand side fails off the solution, its evaluation guard and a non-finite
  derivative on the accepted path.
"""

from __future__ import annotations

import math
import re
from types import ModuleType
from typing import Any

import numpy as np
import pytest
from benchmark_module import benchmark_module
from scipy.integrate import solve_ivp

import toggledyn as td
from toggledyn.dynamics import integrate as integrate_mod
from toggledyn.dynamics.guards import (
    REACH_STEPS,
    TRIAL_FAILURES,
    GuardedRhs,
    Limits,
    check_reach,
    describe_coordinate,
)
from toggledyn.energy import ledger
from toggledyn.errors import (
    AssemblyError,
    FrictionLockError,
    GuardError,
    LockupError,
    SimulationError,
)


def _generator() -> ModuleType:
    """The benchmark's case generator, imported from its file."""
    return benchmark_module("random_friction_linkages")


# ------------------------------------------------------------ energy books
def _trapezoid_cumulative(y: np.ndarray, t: np.ndarray) -> np.ndarray:
    return np.concatenate(([0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t))))


def _independent_books(res: td.SimulationResult, model: dict[str, Any]) -> dict[str, float]:
    """Energy books of a knee-lever run from the channels and the model dict (J).

    * released: the torsion spring ½k(φ − φ_free)² from the upper link's angle and the
      compression-only workpiece spring ½k·min(|C − W| − L₀, 0)² from the ram's position;
    * kinetic: Σ ½ m v² + ½ J ω² of the three bodies from their velocity channels;
    * friction: ∫ F_j |ω_rel,j| dt (trapezoid on the samples) with the friction load
      F_j of each joint and its relative rate from the body channels;
    * impacts: the kinetic energy lost in the jumps (two samples at one instant).
    """
    ch, t = res.channels, res.t
    drive = model["torsion_springs"]["drive"]
    phi = ch["body.upper.angle"]
    v_drive = 0.5 * drive["stiffness"] * (phi - drive["free_angle"]) ** 2
    work = model["springs"]["workpiece"]
    W = np.asarray(model["ground"]["W"], float)
    dist = np.hypot(ch["body.ram.x"] - W[0], ch["body.ram.y"] - W[1])
    v_work = 0.5 * work["stiffness"] * np.minimum(dist - work["free_length"], 0.0) ** 2
    T = np.zeros_like(t)
    for name, body in model["bodies"].items():
        T += 0.5 * body["mass"] * (ch[f"body.{name}.vx"] ** 2 + ch[f"body.{name}.vy"] ** 2)
        T += 0.5 * body["inertia"] * ch[f"body.{name}.omega"] ** 2
    rel = {"O": ch["body.upper.omega"], "B": ch["body.lower.omega"] - ch["body.upper.omega"],
           "C": ch["body.ram.omega"] - ch["body.lower.omega"], "guide": ch["body.ram.vy"]}
    friction = {j: float(_trapezoid_cumulative(ch[f"friction.{j}.load"] * np.abs(w), t)[-1])
                for j, w in rel.items()}
    jumps = np.flatnonzero(np.diff(t) == 0.0)
    return {"released": float(v_drive[0] - v_drive[-1] + v_work[0] - v_work[-1]),
            "kinetic_start": float(T[0]), "kinetic_end": float(T[-1]),
            "kinetic_max": float(T.max()),
            "friction": float(sum(friction.values())),
            **{f"friction.{j}": v for j, v in friction.items()},
            "impacts": float(np.sum(T[jumps] - T[jumps + 1])), "jumps": float(len(jumps)),
            "kinetic_channel_error": float(np.max(np.abs(T - ch["energy.kinetic"])))}


# ------------------------------------------------------------- knee lever
@pytest.mark.parametrize("mu", [0.001, 0.1])
def test_knee_lever_press_rests_on_its_stop_with_closed_books(mu: float) -> None:
    gen = _generator()
    stop_deg = -95.0
    model = gen.knee_lever_model(mu=mu, stop_deg=stop_deg)
    mech = td.model_from_dict(model)
    res = td.simulate(mech)  # default settings: adaptive DOP853, coupled friction

    assert res.settings["engine"] == "single-assembly"
    assert res.settings["provider"] == "exact"
    assert res.settings["friction"] == "coupled"
    assert res.status == "rest", res.message
    assert res.events[-1].kind == "rest"
    assert "over_centre" in res.events[-1].name
    assert math.degrees(res.theta[-1]) == pytest.approx(stop_deg, abs=1e-9)
    assert res.omega[-1] == 0.0
    # it went over centre: the knee straightened (−90°) before the stop
    assert res.theta.min() < math.radians(-90.0) < res.theta[0]
    assert len(res.impacts) >= 2  # it rebounds before settling on the stop

    # the code's books
    assert res.closure_residual_rel < 1e-8
    assert ledger(res, mech).residual_rel < 1e-8

    # the books again, independently: released = ΔT + friction + impacts
    b = _independent_books(res, model)
    assert b["kinetic_channel_error"] < 1e-9 * b["kinetic_max"]
    assert b["kinetic_start"] == 0.0
    assert b["kinetic_end"] == pytest.approx(0.0, abs=1e-12)
    assert b["released"] > 1.0  # J: the drive spring's work over −50° … −95°
    assert b["jumps"] == len(res.impacts)
    assert b["impacts"] == pytest.approx(sum(e.data["loss_J"] for e in res.impacts),
                                         rel=1e-9)
    residual = b["released"] - (b["kinetic_end"] - b["kinetic_start"]) - b["friction"] \
        - b["impacts"]
    # the trapezoid rule on the output samples limits the friction integral's accuracy
    assert abs(residual) < 1e-4 * b["released"]
    # friction is Coulomb's law on the reported reactions: μ r |R| (pins), μ · edge loads
    ch = res.channels
    for j, spec in model["joints"].items():
        arm = spec["pin_radius"] if spec["type"] == "revolute" else 1.0
        expected = spec["mu"] * arm * ch[f"reaction.{j}.magnitude"]
        np.testing.assert_allclose(ch[f"friction.{j}.load"], expected, rtol=1e-7,
                                   atol=1e-9 * float(expected.max()))
        # and each joint's integrated loss agrees with the quadrature above
        assert ch[f"friction.{j}.energy"][-1] == pytest.approx(b[f"friction.{j}"], rel=1e-3)
    # friction takes a share of the energy in proportion to μ
    assert 1e-4 * mu < b["friction"] / b["released"] < 10.0 * mu


# ------------------------------------------------------- random linkages
#: (seed, index) of benchmark cases whose trial stages fail on the current code
#: (``rejected_trial_stages`` 3, 6 and 20) and that aborted before commit 0546138 with
#: "the mechanism self-locks" at a coordinate off the motion: a crank-rocker, an
#: equal-link knee-lever press (old abort at θ = −180°) and an offset slider-crank.
#: Cases that end at a lock-up are not among them: their books close only to ~1e-5
#: (the approach to the fold), with or without rejected trial stages.
RANDOM_CASES: list[tuple[int, int]] = [(11, 12), (11, 31), (11, 42)]


@pytest.mark.parametrize(("seed", "index"), RANDOM_CASES)
def test_random_linkage_with_failing_trial_stages_completes(seed: int, index: int) -> None:
    case = _generator().make_case(seed, index)
    mech = td.model_from_dict(case.model)
    res = td.simulate(mech)
    assert res.settings["rejected_trial_stages"] > 0, case.description
    assert res.success
    assert res.status in ("t_end", "rest", "stuck", "stalled", "lockup"), res.message
    assert res.closure_residual_rel < 1e-6, case.description
    assert ledger(res, mech).residual_rel < 1e-6
    assert np.all(np.isfinite(res.theta))
    assert np.all(np.isfinite(res.omega))
    # the motion advanced: kinetic energy was gained from the drive
    assert res.channels["energy.kinetic"].max() > 0.0


@pytest.mark.parametrize(("seed", "index"), [(11, 114)])
def test_kink_touched_at_a_restart_does_not_chatter(seed: int, index: int) -> None:
    """An in-line slider-crank (μ = 0.0021) whose guide edge-load kink is touched, not
    crossed, right after a restart: it used to restart there until "more than 10000
    restarts at force-law kinks"; it must run to t_end with closed books."""
    case = _generator().make_case(seed, index)
    mech = td.model_from_dict(case.model)
    res = td.simulate(mech)
    assert res.status == "t_end", res.message
    assert res.t[-1] == pytest.approx(case.model["operations"][0]["t_end"], rel=1e-12)
    assert res.closure_residual_rel < 1e-6
    assert ledger(res, mech).residual_rel < 1e-6


def test_release_next_to_a_limit_position_moves_through_it() -> None:
    """A double-rocker (μ = 0.024) released at −66.6°, 4.9° from the limit position of
    its driving joint (−71.52°): it used to abort with "self-locks at θ = −1.24829" (a
    trial stage past the limit), then, once trial stages were guarded, to restart 200
    empty phases, then to be reported ``stuck`` — trial stages past the limit were
    answered with the state at the limit, and the first step stalled on them.  Trial
    stages past a limit now fail (the step shrinks), and the accepted motion runs to the
    limit position and on, in another joint's coordinate: the limit is reached, not
    passed, the books close and no lock-up is reported."""
    case = _generator().make_case(11, 117)
    theta0 = case.model["operations"][0]["theta0"]
    mech = td.model_from_dict(case.model)
    res = td.simulate(mech)
    assert res.status == "t_end", res.message
    limit = -1.2482862  # the limit position of joint A (rad), located by the path scan
    assert limit - 1e-7 <= res.theta.min() < limit + 1e-4  # reached (on the samples)
    assert res.theta.max() <= theta0 + 1e-9
    assert any(e.kind == "switch" for e in res.events)
    assert not any(e.kind in ("lockup", "stuck") for e in res.events)
    assert res.closure_residual_rel < 1e-6
    assert ledger(res, mech).residual_rel < 1e-6


def test_the_compiled_engine_leaves_a_fold_of_its_coordinate_to_the_exact_engine() -> None:
    """A double-rocker (μ = 0.0022) whose driven rocker swings into the limit position
    of its joint (−40.03°) and on through it in another joint's coordinate.  On the
    compiled engine (``engine="auto"``, what ``toggledyn run`` takes) the kernel used to
    integrate the tables' I(θ) → ∞ towards the fold, turn back 0.4° short of it and end
    at t_end with books open by 317 % of the energy held; the tables now stop where the
    exact engine changes chart, the run leaves them and the exact engine takes it,
    declared in the settings."""
    case = _generator().make_case(11, 25)
    mech = td.model_from_dict(case.model)
    res = td.simulate(mech, engine="auto")
    assert "status 'range'" in res.settings["fallback"]
    assert res.settings["engine"] == "single-assembly"
    assert res.status == "t_end", res.message
    assert any(e.kind == "switch" for e in res.events)
    limit = math.radians(-40.0290552)  # the limit position of the driven joint
    assert limit - 1e-6 <= res.theta.max() < limit + 1e-4  # reached, not passed
    assert res.closure_residual_rel < 1e-8
    assert ledger(res, mech).residual_rel < 1e-8


def test_a_solve_next_to_a_limit_position_records_no_false_lock_up() -> None:
    """The double-rocker of case (11, 117) has limit positions of its driving joint at
    −1.2482863 and −0.7187609 rad.  A position solve 1e-7 rad inside the lower one used
    to start from the lock-up's own state (singular Jacobian), fail to step away and
    record a lock-up in the *other* direction there, after which every θ above it was
    refused ("lies beyond the lock-up").  Both solves must assemble, the limits stay the
    two of the branch, and the states there satisfy the loop closure."""
    case = _generator().make_case(11, 117)
    mech = td.model_from_dict(case.model)
    path = td.Dynamics(mech).path
    path.scan(path.theta0 - math.pi / 2, path.theta0 + math.pi / 2)
    lower, upper = path.limits[-1].theta, path.limits[1].theta
    assert lower == pytest.approx(-1.2482863, abs=1e-6)
    assert upper == pytest.approx(-0.7187609, abs=1e-6)
    for th in (lower + 1e-7, -0.94, upper - 1e-7):
        ks = path.state(th)
        assert ks.theta == th
        assert float(np.max(np.abs(path._residual(ks.q, th)[0]))) < 1e-9 * path.scale
    assert sorted(path.limits) == [-1, 1]
    assert (path.limits[-1].theta, path.limits[1].theta) == (lower, upper)


# ----------------------------------------------------------------- guards
_W, _Z = 10.0, 0.1  # rad/s, damping ratio of the test oscillator


def _oscillator(t: float, y: np.ndarray) -> np.ndarray:
    """θ'' = −ω²θ − 2ζωθ' (θ in rad); from θ = 1, θ' = 0 the motion keeps |θ| ≤ 1."""
    return np.array([y[1], -_W * _W * y[0] - 2.0 * _Z * _W * y[1]])


def _oscillator_exact(t: np.ndarray) -> np.ndarray:
    wd = _W * math.sqrt(1.0 - _Z * _Z)
    return np.exp(-_Z * _W * t) * (np.cos(wd * t) + _Z * _W / wd * np.sin(wd * t))


def _locking_beyond(theta_lock: float):  # type: ignore[no-untyped-def]
    def fn(t: float, y: np.ndarray) -> np.ndarray:
        if abs(y[0]) > theta_lock:
            raise FrictionLockError(f"joint friction has no consistent solution at θ = {y[0]}")
        return _oscillator(t, y)
    return fn


def test_guard_turns_a_trial_stage_failure_into_a_shorter_step() -> None:
    fn = _locking_beyond(1.2)  # never reached by the motion (|θ| ≤ 1)
    kw: dict[str, Any] = {"method": "DOP853", "rtol": 1e-10, "atol": 1e-12,
                          "first_step": 1.0, "dense_output": True}
    # unguarded, the first (too long) step's trial stages leave the safe region: abort
    with pytest.raises(FrictionLockError):
        solve_ivp(fn, (0.0, 2.0), [1.0, 0.0], **kw)
    guard = GuardedRhs(fn, where="oscillator")
    sol = solve_ivp(guard, (0.0, 2.0), [1.0, 0.0], **kw)
    ref = solve_ivp(_oscillator, (0.0, 2.0), [1.0, 0.0], **kw)
    assert sol.status == 0
    assert ref.status == 0
    assert guard.rejected_trials > 0
    assert isinstance(guard.last_failure, FrictionLockError)
    assert guard.evaluations == sol.nfev
    ts = np.linspace(0.0, 2.0, 201)
    np.testing.assert_allclose(sol.sol(ts)[0], _oscillator_exact(ts), atol=1e-8)
    np.testing.assert_allclose(sol.sol(ts)[0], ref.sol(ts)[0], atol=1e-8)
    assert np.max(np.abs(sol.y[0])) <= 1.0 + 1e-9  # every accepted state is on the motion


def test_trial_stage_far_beyond_the_solved_branch_is_refused_not_walked() -> None:
    """A trial coordinate more than REACH_STEPS path steps beyond the solved range is a
    trial failure (the step shrinks) and solves no anchor; nearer ones extend the path."""
    dyn = td.Dynamics(td.model_from_dict(_generator().knee_lever_model(mu=0.1)))
    path = dyn.path
    lo, hi = path.range()
    far = lo - (REACH_STEPS + 5) * path.step
    with pytest.raises(AssemblyError, match="beyond the solved range") as info:
        check_reach(path, far, "operation 'press'")
    assert not isinstance(info.value, LockupError)  # a trial failure, not a lock-up
    assert isinstance(info.value, TRIAL_FAILURES)
    assert path.range() == (lo, hi)  # nothing was solved
    near = lo - 10 * path.step
    check_reach(path, near, "operation 'press'")
    path.state(near)
    assert path.range()[0] <= near  # the motion's own reach extends the branch


def test_evaluation_guard_names_its_option() -> None:
    guard = GuardedRhs(_oscillator, where="oscillator", limits=Limits(max_evaluations=50))
    with pytest.raises(GuardError, match="max_evaluations"):
        solve_ivp(guard, (0.0, 20.0), [1.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-14)
    assert guard.evaluations == 51
    # through the public entry point: a whole knee-lever run needs thousands
    mech = td.model_from_dict(_generator().knee_lever_model(mu=0.1))
    with pytest.raises(GuardError, match="max_evaluations") as info:
        td.simulate(mech, limits=Limits(max_evaluations=50))
    assert "operation 'press'" in str(info.value)
    assert " deg" in str(info.value)


def test_non_finite_derivative_on_the_motion_is_an_error_naming_the_state() -> None:
    describe = describe_coordinate(["theta"], [True])

    def fn(t: float, y: np.ndarray) -> np.ndarray:
        out = _oscillator(t, y)
        if y[0] < 0.5:  # reached by the motion near t = 0.11 s
            out[1] = math.inf
        return out
    guard = GuardedRhs(fn, where="oscillator", describe=describe)
    sol = solve_ivp(guard, (0.0, 2.0), [1.0, 0.0], method="DOP853", rtol=1e-10, atol=1e-12)
    assert sol.status == -1  # the stepper gives up; it does not hang
    assert np.all(np.isfinite(sol.y))  # no NaN among the accepted states
    t_last, y_last = float(sol.t[-1]), sol.y[:, -1]
    assert y_last[0] >= 0.5
    assert y_last[0] == pytest.approx(0.5, abs=1e-6)
    err = guard.confirm(t_last, y_last, sol.message)
    assert isinstance(err, SimulationError)
    text = str(err)
    assert "non-finite" in text
    assert "theta = " in text
    assert f"{math.degrees(y_last[0]):.6g}" in text  # the state, in the model's units


def test_non_finite_derivative_in_a_simulation_names_the_coordinate(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The same through ``toggledyn.simulate``: the equation of motion made non-finite
    beyond −70° of the knee lever's crank (on the motion) ends the run with a
    SimulationError that names the coordinate O in degrees."""
    original = integrate_mod._Model._rhs_exact

    def broken(self: Any, t: float, y: np.ndarray) -> np.ndarray:
        out = original(self, t, y)
        if y[0] < math.radians(-70.0):
            out[1] = math.nan
        return out
    monkeypatch.setattr(integrate_mod._Model, "_rhs_exact", broken)
    mech = td.model_from_dict(_generator().knee_lever_model(mu=0.001))
    with pytest.raises(SimulationError, match="non-finite") as info:
        td.simulate(mech)
    text = str(info.value)
    assert "operation 'press'" in text
    # the last accepted state, on the motion, in degrees: just short of −70°
    found = re.search(r"O = (-?[0-9.]+) deg", text)
    assert found is not None, text
    assert float(found.group(1)) == pytest.approx(-70.0, abs=1e-3)
