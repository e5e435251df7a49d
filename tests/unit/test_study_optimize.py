"""Optimization studies against problems with known optima.

* Analytic: minimize (a − 1.2)² + (b − 1.5)² subject to a + b ≤ 2, a = k / 1000 N/m,
  b = 10 μ: the optimum is the projection (0.85, 1.15) — k = 850 N/m, μ = 0.115 — with
  the constraint active and the objective 0.245.
* Real model: the four-bar toggle without gravity and friction is driven by its spring
  alone, so its motion time scales as 1/√k and the energy released as k.  The least
  energy that reaches the stop within T is at k* = k₀ (t₀ / T)² with t₀ the time at k₀.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import pytest

import toggledyn as td
from toggledyn.design import variant
from toggledyn.design.study import run_study, study_from_dict

REGISTRY = {"f": ("J", "objective"), "g": ("", "a + b")}
CALLS: list[dict[str, float]] = []


def quadratic(design: Mapping[str, float]) -> dict[str, float]:
    CALLS.append(dict(design))
    a = design["springs.drive.stiffness"] / 1000.0
    b = design["joints.A.mu"] * 10.0
    return {"f": (a - 1.2) ** 2 + (b - 1.5) ** 2, "g": a + b}


def _study(method: str, **opt: Any) -> Any:
    return study_from_dict({
        "kind": "optimize", "model": "fourbar-toggle",
        "variables": [{"path": "springs.drive.stiffness", "lower": "0.1 kN/m",
                       "upper": "2 kN/m", "start": "500 N/m"},
                      {"path": "joints.A.mu", "lower": 0.0, "upper": 0.5, "start": 0.05}],
        "optimize": {"objective": "f", "method": method, "tol": 1e-10, "fd_step": 1e-5,
                     "maxiter": 200, "constraints": [{"response": "g", "max": 2.0}], **opt}},
        registry=REGISTRY)


@pytest.mark.parametrize(("method", "tol_k", "tol_mu"), [
    ("SLSQP", 0.05, 1e-5), ("COBYLA", 0.05, 1e-5), ("COBYQA", 0.05, 1e-5),
    ("differential_evolution", 1.0, 1e-4)])
def test_known_optimum_is_found(method: str, tol_k: float, tol_mu: float) -> None:
    CALLS.clear()
    res = run_study(_study(method, popsize=10), evaluator=quadratic, workers=1)
    s = res.summary
    opt = s["optimum"]
    assert opt["inputs"]["springs.drive.stiffness"] == pytest.approx(850.0, abs=tol_k)
    assert opt["inputs"]["joints.A.mu"] == pytest.approx(0.115, abs=tol_mu)
    assert opt["objective"] == pytest.approx(0.245, abs=1e-5)
    assert opt["feasible"]
    assert s["active_constraints"] == ["g"]
    start = 0.5 - 1.2, 0.5 - 1.5
    f0 = start[0] ** 2 + start[1] ** 2
    assert s["start"]["objective"] == pytest.approx(f0)
    assert s["saving"] == pytest.approx(f0 - opt["objective"])
    assert s["saving_pct"] == pytest.approx(100 * (f0 - opt["objective"]) / f0)
    assert s["history"][0]["iteration"] == 0
    # objective and constraint share one evaluation per design
    assert len(CALLS) == len(res.records) == s["evaluations"]
    assert [r.index for r in res.records] == list(range(len(res.records)))
    keys = {tuple(sorted(c.items())) for c in CALLS}
    assert len(keys) == len(CALLS)


def test_maximize_and_no_constraints() -> None:
    res = run_study(study_from_dict({
        "kind": "optimize", "model": "fourbar-toggle",
        "variables": [{"path": "springs.drive.stiffness", "lower": 100, "upper": 2000},
                      {"path": "joints.A.mu", "lower": 0.0, "upper": 0.5, "start": 0.2}],
        "optimize": {"objective": "f", "sense": "max", "fd_step": 1e-5}},
        registry=REGISTRY), evaluator=quadratic, workers=1)
    opt = res.summary["optimum"]["inputs"]
    # from (0.5, 2) uphill to the farthest corner from (1.2, 1.5) in [0.1, 2] x [0, 5]
    assert opt == {"springs.drive.stiffness": 100.0, "joints.A.mu": 0.5}
    assert res.summary["active_constraints"] == []


def test_failed_designs_are_infeasible_not_fatal() -> None:
    from toggledyn.errors import SimulationError

    def fragile(design: Mapping[str, float]) -> dict[str, float]:
        if design["springs.drive.stiffness"] > 1500:
            raise SimulationError("diverged")
        return quadratic(design)

    res = run_study(_study("COBYLA", rhobeg=0.5), evaluator=fragile, workers=1)
    assert res.summary["optimum"]["feasible"]
    assert res.summary["optimum"]["inputs"]["springs.drive.stiffness"] == pytest.approx(
        850.0, abs=0.5)


def test_real_model_least_energy_under_a_time_limit() -> None:
    base = variant(td.load_model("fourbar-toggle"), {"gravity[1]": 0.0})
    t0 = td.simulate(base, friction="off").t_end
    T = 0.9 * t0
    k_star = 500.0 * (t0 / T) ** 2
    res = run_study(study_from_dict({
        "kind": "optimize", "model": "fourbar-toggle", "set": {"gravity[1]": 0.0},
        "simulation": {"friction": "off"},
        "variables": [{"path": "springs.drive.stiffness", "lower": "500 N/m",
                       "upper": "1 kN/m", "start": "900 N/m"}],
        "optimize": {"objective": "energy_released_J",
                     "constraints": [{"response": "t_final_s", "max": T}, "closed"]}}),
        workers=1)
    s = res.summary
    assert s["optimum"]["inputs"]["springs.drive.stiffness"] == pytest.approx(k_star, rel=1e-5)
    assert s["active_constraints"] == ["t_final_s"]
    assert s["optimum"]["responses"]["t_final_s"] == pytest.approx(T, rel=1e-6)
    assert s["saving_pct"] == pytest.approx(100 * (900 - k_star) / 900, rel=1e-4)
