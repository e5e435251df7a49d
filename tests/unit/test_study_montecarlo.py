"""Monte Carlo studies: zero spread gives the deterministic answer on a real model;
samples are reproducible by index; distributions have their stated moments; the
probability of failure and its confidence interval are the binomial ones.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pytest
from scipy.stats import binomtest

import toggledyn as td
from toggledyn.design.responses import compute_responses
from toggledyn.design.study import montecarlo_sample, run_study, study_from_dict

REGISTRY = {"y": ("", "sum of the inputs"), "ok": ("", "y below 1")}


def linear(design: Mapping[str, float]) -> dict[str, float]:
    y = design["joints.A.mu"] + design.get("@friction", 1.0) - 1.0
    return {"y": y, "ok": float(y < 0.16)}


def _mc(n: int, seed: int = 7, **mc: Any) -> Any:
    return study_from_dict({
        "kind": "montecarlo", "model": "fourbar-toggle", "responses": ["y"],
        "variables": [{"path": "joints.A.mu", "distribution": "normal", "sd": "10%"}],
        "montecarlo": {"n": n, "seed": seed, "success": "ok",
                       "friction_growth": {"distribution": "uniform", "lower": 1.0,
                                           "upper": 1.02}, **mc}}, registry=REGISTRY)


def test_zero_spread_equals_the_deterministic_answer() -> None:
    study = study_from_dict({
        "kind": "montecarlo", "model": "toggle-clamp", "simulation": {"friction": "off"},
        "responses": ["t_final_s", "energy_released_J", "peak_reaction_N"],
        "variables": [
            {"path": "torsion_springs.handle_spring.stiffness", "distribution": "normal",
             "sd": 0},
            {"path": "joints.O.pin_radius", "distribution": "tolerance", "tolerance": "0%"},
            {"path": "hard_stops.handle_stop.restitution", "distribution": "uniform",
             "lower": 0.4, "upper": 0.4}],
        "closing": {"springs": ["handle_spring"]},
        "montecarlo": {"n": 3, "seed": 1, "success": "closed",
                       "friction_growth": {"distribution": "normal", "mean": 1.0, "sd": 0},
                       "spring_relaxation": {"distribution": "uniform", "lower": 1.0,
                                             "upper": 1.0, "mode": "stiffness"}}})
    res = run_study(study, workers=1)
    assert {v.path for v in study.variables} >= {"@friction", "@relaxation"}
    names = list(study.evaluated_responses)
    truth = compute_responses(td.load_model("toggle-clamp"), None, names, {"friction": "off"})
    assert truth["closed"] == 1.0
    for r in res.records:
        assert r.responses == truth
    s = res.summary
    assert s["failures"] == 0
    assert s["p_fail"] == 0.0
    assert s["ci"][0] == 0.0
    assert s["ci"][1] == pytest.approx(1 - 0.025 ** (1 / 3))  # Clopper-Pearson, k = 0
    assert s["statistics"]["t_final_s"]["sd"] == 0.0


def test_samples_are_reproducible_by_index() -> None:
    a, b = _mc(50), _mc(200)
    assert [montecarlo_sample(a, i) for i in range(50)] == [montecarlo_sample(b, i)
                                                            for i in range(50)]
    assert montecarlo_sample(a, 3) != montecarlo_sample(_mc(50, seed=8), 3)
    r1 = run_study(a, evaluator=linear, workers=1)
    r2 = run_study(a, evaluator=linear, workers=1, chunk_size=7)
    assert [r.inputs for r in r1.records] == [r.inputs for r in r2.records]


def test_distributions_and_failure_probability() -> None:
    study = _mc(4000)
    res = run_study(study, evaluator=linear, workers=1)
    mu = np.array([r.inputs["joints.A.mu"] for r in res.records])
    fr = np.array([r.inputs["@friction"] for r in res.records])
    assert mu.mean() == pytest.approx(0.15, abs=4 * 0.015 / np.sqrt(4000))
    assert mu.std() == pytest.approx(0.015, rel=0.05)
    assert fr.min() >= 1.0
    assert fr.max() <= 1.02
    assert fr.mean() == pytest.approx(1.01, abs=4 * 0.02 / np.sqrt(12 * 4000))
    k = sum(r.get("ok") == 0.0 for r in res.records)
    s = res.summary
    assert s["failures"] == k
    assert s["p_fail"] == k / 4000
    ci = binomtest(k, 4000).proportion_ci(0.95, method="exact")
    assert s["ci"] == pytest.approx([ci.low, ci.high])
    w = run_study(_mc(4000, ci="wilson", confidence=0.9), evaluator=linear, workers=1)
    ci = binomtest(k, 4000).proportion_ci(0.9, method="wilson")
    assert w.summary["ci"] == pytest.approx([ci.low, ci.high])
    st = s["statistics"]["y"]
    y = np.array([r.get("y") for r in res.records])
    assert st["mean"] == pytest.approx(y.mean())
    assert st["p95"] == pytest.approx(np.percentile(y, 95))


def test_tolerance_band_and_errors_counted_as_failures() -> None:
    from toggledyn.errors import SimulationError

    def picky(design: Mapping[str, float]) -> dict[str, float]:
        if design["joints.A.mu"] > 0.16:
            raise SimulationError("stalled")
        return linear(design)

    study = study_from_dict({
        "kind": "montecarlo", "model": "fourbar-toggle", "responses": ["y"],
        "variables": [{"path": "joints.A.mu", "distribution": "tolerance",
                       "tolerance": 0.015}],
        "montecarlo": {"n": 400, "success": "ok"}}, registry=REGISTRY)
    res = run_study(study, evaluator=picky, workers=1)
    mu = np.array([r.inputs["joints.A.mu"] for r in res.records])
    assert mu.min() >= 0.135
    assert mu.max() <= 0.165
    n_err = int((mu > 0.16).sum())
    assert n_err > 0
    assert res.summary["errors"] == n_err == len(res.failed)
    assert "SimulationError: stalled" in res.summary["error_messages"]
    assert res.summary["failures"] == n_err  # ok is true for every simulated one
    excl = study_from_dict({
        "kind": "montecarlo", "model": "fourbar-toggle", "responses": ["y"],
        "variables": [{"path": "joints.A.mu", "distribution": "tolerance",
                       "tolerance": 0.015}],
        "montecarlo": {"n": 400, "success": "ok", "errors": "exclude"}}, registry=REGISTRY)
    r2 = run_study(excl, evaluator=picky, workers=1)
    assert r2.summary["counted"] == 400 - n_err
    assert r2.summary["failures"] == 0
