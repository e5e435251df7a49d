"""Coupled assemblies against closed forms and against the single-assembly engine."""

from __future__ import annotations

import math

import numpy as np
import pytest

import toggledyn as td
from toggledyn.dynamics.coupled import CoupledSettings, simulate_coupled
from toggledyn.energy import ledger
from toggledyn.model.loader import model_from_dict


def two_masses(k1: float = 1000.0, k12: float = 500.0, m1: float = 1.0, m2: float = 2.0,
               stop: dict | None = None, omega2: float = 0.0, x1: float = 0.06,
               couple: bool = True) -> td.Mechanism:
    """Two sliders on parallel x guides: ground —k1— m1 —k12— m2 (springs along x)."""
    data = {
        "name": "two-masses",
        "ground": {"O": [0.0, 0.0], "G2": [0.15, 0.0]},
        "bodies": {"m1": {"mass": m1, "inertia": 1e-3, "points": {"P": [0.0, 0.0]}},
                   "m2": {"mass": m2, "inertia": 1e-3, "points": {"P": [0.0, 0.0]},
                          "pose": [0.15, 0.0, 0.0]}},
        "joints": {"g1": {"type": "prismatic", "guide": "ground.O", "slider": "m1.P"},
                   "g2": {"type": "prismatic", "guide": "ground.G2", "slider": "m2.P"}},
        "springs": {"k1": {"a": "ground.O", "b": "m1.P", "stiffness": k1, "free_length": 0.05}},
        "operations": [{"name": "free", "coordinate": "g1", "theta0": x1, "t_end": 0.5,
                        "assemblies": [{"coordinate": "g2", "theta0": 0.0,
                                        "omega0": omega2}]}],
    }
    if couple:
        data["springs"]["k12"] = {"a": "m1.P", "b": "m2.P", "stiffness": k12,
                                  "free_length": 0.1}
    if stop:
        data["hard_stops"] = {"wall": {"output": "joint.g2.coordinate", **stop}}
    return model_from_dict(data)


def test_two_coupled_masses_match_the_modal_solution() -> None:
    k1, k12, m1, m2 = 1000.0, 500.0, 1.0, 2.0
    r = simulate_coupled(two_masses(k1, k12, m1, m2), friction="off",
                         settings=CoupledSettings(rtol=1e-11, atol=1e-14))
    # x1 = 0.05 + u1 (k1 free length), x2 = u2: M u'' = -K u, u(0) = (0.01, 0), u'(0) = 0
    M = np.diag([m1, m2])
    K = np.array([[k1 + k12, -k12], [-k12, k12]])
    w2, V = np.linalg.eig(np.linalg.solve(M, K))
    c = np.linalg.solve(V, [0.01, 0.0])
    u = (V * c) @ np.cos(np.sqrt(w2)[:, None] * r.t[None, :])
    x1 = r["assembly.g1.theta"] - 0.05
    x2 = r["assembly.g2.theta"]
    err = max(np.max(np.abs(x1 - u[0])), np.max(np.abs(x2 - u[1])))
    assert err < 1e-9  # of a 10 mm amplitude
    assert r.closure_residual_rel < 1e-9


@pytest.mark.parametrize("e", [0.0, 1.0])
def test_capture_of_a_contact_mass(e: float) -> None:
    """A 2 kg mass at 0.5 m/s hits a stop: e = 0 loses ½ m v² = 0.25 J, e = 1 nothing."""
    mech = two_masses(couple=False, omega2=0.5, stop={"max": 0.01, "restitution": e})
    r = simulate_coupled(mech, friction="off", t_end=0.05)
    imp = [ev for ev in r.events if ev.kind == "impact"]
    assert imp, "the mass must reach the stop"
    first = imp[0]
    assert first.data["loss_J"] == pytest.approx(0.5 * 2.0 * (1 - e * e) * 0.25, abs=1e-12)
    assert first.t == pytest.approx(0.01 / 0.5, rel=1e-9)
    L = ledger(r, mech)
    assert L.residual_rel < 1e-9
    if e == 0.0:
        assert r["assembly.g2.omega"][-1] == 0.0  # captured: it rests on the stop


def test_one_assembly_through_the_coupled_engine_matches_the_single_engine() -> None:
    """Second method: the coupled engine with one assembly vs the validated engine."""
    mech = td.load_model("fourbar-toggle")
    a = td.simulate(mech, friction="off", integrator=td.Adaptive(rtol=1e-12, atol=1e-14))
    b = simulate_coupled(mech, friction="off", settings=CoupledSettings(rtol=1e-12, atol=1e-14),
                         t_end=a.t[-1])
    # compare at the sample times the two share (linear interpolation would add its own
    # error): every other coupled sample is one of the single engine's
    ia = np.searchsorted(a.t, b.t)
    ia = np.clip(ia, 0, len(a.t) - 1)
    same = np.abs(a.t[ia] - b.t) <= 1e-12 * a.t[-1]
    assert same.sum() > 300
    assert np.max(np.abs(b.theta[same] - a.theta[ia[same]])) < 1e-8


def test_coupled_friction_matches_the_single_engine() -> None:
    mech = td.load_model("slider-crank-toggle")
    a = td.simulate(mech, friction="coupled", integrator=td.Adaptive(rtol=1e-11))
    b = simulate_coupled(mech, friction="coupled", settings=CoupledSettings(rtol=1e-11,
                                                                           atol=1e-13))
    assert b.status == a.status
    assert b.theta[-1] == pytest.approx(a.theta[-1], abs=1e-6 * max(1.0, abs(a.theta[-1])))
    fa, fb = a.channels["energy.friction"][-1], b.channels["energy.friction"][-1]
    assert fb == pytest.approx(fa, rel=1e-5)


def test_hunt_crossley_contact_restitution() -> None:
    """A mass dropped on a linear Hunt–Crossley contact leaves it slower; the energy lost
    is what the contact dissipated, and the books close."""
    data = {
        "name": "drop",
        "ground": {"O": [0.0, 0.0], "W": [0.0, 0.0]},
        "bodies": {"m": {"mass": 1.0, "inertia": 1e-3, "points": {"P": [0.0, 0.0]},
                         "pose": [0.0, 0.01, 0.0]}},
        "joints": {"g": {"type": "prismatic", "guide": "ground.O", "slider": "m.P",
                         "axis": [0, 1]}},
        "contacts": {"c": {"a": "ground.W", "b": "m.P", "axis": [0, 1], "stiffness": 1e6,
                           "exponent": 1.0, "restitution": 0.8, "law": "hunt-crossley"}},
        "operations": [{"name": "drop", "coordinate": "g", "theta0": 0.01, "omega0": -1.0,
                        "t_end": 0.03}],
    }
    mech = model_from_dict(data)
    r = td.simulate(mech, friction="off")
    kinds = [e.kind for e in r.events]
    assert "touch" in kinds
    assert "separation" in kinds
    sep = next(e for e in r.events if e.kind == "separation")
    v_out = float(np.interp(sep.t, r.t, r["assembly.g.omega"]))
    # Hunt–Crossley with a linear spring: the exit speed ratio is near e for small χ·v
    assert 0.75 < v_out / 1.0 < 0.85
    L = ledger(r, mech)
    assert L.contacts["c"] == pytest.approx(0.5 * (1 - v_out ** 2), rel=1e-6)
    assert L.residual_rel < 1e-6  # the bound; 7e-8 at the default rtol 1e-9
    assert math.isfinite(r.closure_residual_rel)
