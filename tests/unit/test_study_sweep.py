"""Sweeps (1-D and 2-D grids, Latin hypercube) and local sensitivities.

References: the grid is the Cartesian product of the stated values; a Latin hypercube
puts exactly one sample in each of the n equal strata of every variable; the
normalized sensitivity of r = k² μ^(−1/2) is 2 to k and −1/2 to μ (central differences
are exact to O(h²)).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import pytest

from toggledyn.design.study import run_study, study_from_dict, sweep_designs

REGISTRY = {"r": ("J", "k^2 / sqrt(mu)"), "s": ("", "k + mu")}


def power(design: Mapping[str, float]) -> dict[str, float]:
    k = design["springs.drive.stiffness"]
    mu = design.get("joints.A.mu", 0.15)
    return {"r": k ** 2 * mu ** -0.5, "s": k + mu}


def test_grids_1d_and_2d() -> None:
    one = study_from_dict({
        "kind": "sweep", "model": "fourbar-toggle", "responses": ["r"],
        "variables": [{"path": "springs.drive.stiffness", "lower": "0.4 kN/m",
                       "upper": "0.8 kN/m", "n": 5}]}, registry=REGISTRY)
    designs, shape = sweep_designs(one)
    assert shape == (5,)
    assert [d["springs.drive.stiffness"] for d in designs] == [400, 500, 600, 700, 800]
    two = study_from_dict({
        "kind": "sweep", "model": "fourbar-toggle", "responses": ["r", "s"],
        "variables": [{"path": "springs.drive.stiffness", "lower": 400, "upper": 800, "n": 3},
                      {"path": "joints.A.mu", "values": [0.1, 0.2]}]}, registry=REGISTRY)
    res = run_study(two, evaluator=power, workers=1)
    assert res.summary["grid_shape"] == [3, 2]
    got = [(r.inputs["springs.drive.stiffness"], r.inputs["joints.A.mu"]) for r in res.records]
    assert got == [(400, 0.1), (400, 0.2), (600, 0.1), (600, 0.2), (800, 0.1), (800, 0.2)]
    ext = res.summary["extremes"]["r"]
    assert ext["max"] == pytest.approx(800 ** 2 / math.sqrt(0.1))
    assert ext["max_at"] == {"springs.drive.stiffness": 800.0, "joints.A.mu": 0.1}


def test_latin_hypercube_strata_and_seed() -> None:
    def make(seed: int) -> object:
        return study_from_dict({
            "kind": "sweep", "model": "fourbar-toggle", "responses": ["r"],
            "sampling": {"method": "lhs", "n": 20, "seed": seed},
            "variables": [{"path": "springs.drive.stiffness", "lower": 400, "upper": 800},
                          {"path": "joints.A.mu", "lower": 0.1, "upper": 0.3}]},
            registry=REGISTRY)

    designs, shape = sweep_designs(make(1))  # type: ignore[arg-type]
    assert shape is None
    assert len(designs) == 20
    k = np.array([d["springs.drive.stiffness"] for d in designs])
    mu = np.array([d["joints.A.mu"] for d in designs])
    assert sorted(np.floor((k - 400) / 400 * 20).astype(int)) == list(range(20))
    assert sorted(np.floor((mu - 0.1) / 0.2 * 20).astype(int)) == list(range(20))
    assert designs == sweep_designs(make(1))[0]  # type: ignore[arg-type]
    assert designs != sweep_designs(make(2))[0]  # type: ignore[arg-type]


def test_normalized_sensitivities_of_a_power_law() -> None:
    study = study_from_dict({
        "kind": "sensitivity", "model": "fourbar-toggle", "responses": ["r", "s"],
        "variables": [{"path": "springs.drive.stiffness"},
                      {"path": "joints.A.mu", "value": 0.2}]}, registry=REGISTRY)
    res = run_study(study, evaluator=power, workers=1)
    s = res.summary
    assert len(res.records) == 5
    assert s["base"]["inputs"] == {"springs.drive.stiffness": 500.0, "joints.A.mu": 0.2}
    assert s["normalized"]["r"]["springs.drive.stiffness"] == pytest.approx(2.0, abs=1e-6)
    assert s["normalized"]["r"]["joints.A.mu"] == pytest.approx(-0.5, abs=1e-6)
    assert s["derivatives"]["s"]["springs.drive.stiffness"] == pytest.approx(1.0, rel=1e-9)
    assert s["normalized"]["s"]["joints.A.mu"] == pytest.approx(0.2 / 500.2, rel=1e-6)
    assert s["ranking"]["r"] == ["springs.drive.stiffness", "joints.A.mu"]
    absolute = study_from_dict({
        "kind": "sensitivity", "model": "fourbar-toggle", "responses": ["r"],
        "sensitivity": {"step": 0.01},
        "variables": [{"path": "springs.drive.stiffness", "step": "1 N/m"}]},
        registry=REGISTRY)
    res = run_study(absolute, evaluator=power, workers=1)
    assert res.summary["steps"] == {"springs.drive.stiffness": 1.0}
    assert [r.inputs["springs.drive.stiffness"] for r in res.records] == [500, 499, 501]


def test_sensitivity_on_a_real_model() -> None:
    """Friction off, no gravity: the time to the stop scales as k^(−1/2) and the energy
    released as k, so their normalized sensitivities to the stiffness are −1/2 and 1."""
    study = study_from_dict({
        "kind": "sensitivity", "model": "fourbar-toggle", "set": {"gravity[1]": 0},
        "simulation": {"friction": "off"}, "responses": ["t_final_s", "energy_released_J"],
        "variables": [{"path": "springs.drive.stiffness"}]})
    s = run_study(study, workers=1).summary["normalized"]
    assert s["t_final_s"]["springs.drive.stiffness"] == pytest.approx(-0.5, abs=1e-5)
    assert s["energy_released_J"]["springs.drive.stiffness"] == pytest.approx(1.0, abs=1e-5)
