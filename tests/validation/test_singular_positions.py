"""Through the limit positions of the chosen coordinate (issue 12, part 1).

A four-bar driven from its rocker and a slider-crank driven from its slider, both with a
crank that turns fully: the driving coordinate reaches the end of its range (the
rocker's two limit positions, the slider's two dead centres) several times, and the
motion must go on — the engine switches the independent coordinate to a
better-conditioned joint and back (``switch`` events), the reported θ stays the
driving joint's and continuous, and no lock-up is reported.

Reference: ``benchmarks/linkage_references.py`` (numpy/scipy only): Lagrange's equation
in the crank angle, regular everywhere on these runs, solved by quadrature of the energy
integral; a simulated sample (t, φ_crank) is judged by θ'(φ)·(t(φ) − t).  Expected:
crank angle within 1e-8 rad, the driving coordinate equal to its closed-form value at
the simulated crank angle, energy books closed to 1e-9.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from benchmark_module import benchmark_module

import toggledyn as td
from toggledyn.model.loader import model_from_dict


def _check(res: td.SimulationResult, ref: object, crank: np.ndarray) -> float:
    errs = [abs(ref.angle_error(t, c)) for t, c in zip(res.t[1:], crank[1:],  # type: ignore[attr-defined]
                                                        strict=True)]
    return max(errs)


def test_four_bar_driven_from_its_rocker_through_its_limit_positions() -> None:
    r = benchmark_module("linkage_references")
    fb = r.FourBar(masses=(0.004, 0.006, 0.005), inertias=(4e-8, 6e-7, 2.6e-7), k=50.0,
                   L0=0.01, W=(0.0, -0.02))
    th0, w0 = math.radians(30.0), 300.0
    ref = r.Reference(fb, th0, w0)
    rocker_rate = fb.kin(th0)[0][2][4] * w0
    mech = model_from_dict(fb.model(30.0, rocker_rate, 0.035, coordinate="O4"))
    res = td.simulate(mech, rtol=1e-11, atol=1e-13, friction="off", stops=(),
                      t_out=np.linspace(0.0, 0.035, 36))
    crank = res.channels["body.crank.angle"]
    assert res.status == "t_end"
    assert (crank[-1] - crank[0]) / (2 * math.pi) > 1.3  # the rocker swings > 2.5 times
    assert _check(res, ref, crank) < 1e-8
    # θ is the rocker joint's angle, continuous, and the closed-form rocker angle
    rocker = np.array([fb.angles(c)[1] for c in crank])
    np.testing.assert_allclose(res.theta, rocker, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(res.theta, res.channels["body.rocker.angle"])
    switches = [e for e in res.events if e.kind == "switch"]
    assert len(switches) >= 4
    assert {e.data["to"] for e in switches} >= {"O4"}
    assert not any(e.kind == "lockup" for e in res.events)
    assert res.closure_residual_rel < 1e-9
    # the rocker's extremes are its closed-form limit positions
    phis = np.linspace(0, 2 * math.pi, 20001)
    lims = [fb.angles(p)[1] for p in phis]
    assert res.theta.max() <= max(lims) + 1e-9
    assert res.theta.min() >= min(lims) - 1e-9


def test_slider_crank_driven_from_its_slider_through_both_dead_centres() -> None:
    r = benchmark_module("linkage_references")
    sc = r.SliderCrank(masses=(0.003, 0.002, 0.005), inertias=(2.5e-8, 1.5e-7, 1e-8),
                       k=100.0, L0=0.03, W=(-0.05, 0.0))
    th0, w0 = math.radians(50.0), 600.0
    ref = r.Reference(sc, th0, w0)
    xrate = float(sc.kin(th0)[1][1][0]) * w0
    mech = model_from_dict(sc.model(50.0, xrate, 0.012, coordinate="guide"))
    res = td.simulate(mech, rtol=1e-10, atol=1e-13, friction="off", stops=(),
                      t_out=np.linspace(0.0, 0.012, 25))
    crank = res.channels["body.crank.angle"]
    assert res.status == "t_end"
    # from 50° past 180° (inner dead centre) and 360° (outer) to beyond 540°
    assert crank[-1] > 3 * math.pi
    assert _check(res, ref, crank) < 1e-8
    x = np.array([sc.kin(c)[1][0][0] for c in crank])
    np.testing.assert_allclose(res.theta, x, rtol=0, atol=1e-11)  # m
    assert sum(e.kind == "switch" for e in res.events) >= 4
    assert not any(e.kind == "lockup" for e in res.events)
    assert res.closure_residual_rel < 1e-9


@pytest.mark.parametrize("integrator", [td.Adaptive(), td.RK4(dt=2e-4)], ids=["adaptive", "rk4"])
def test_a_fold_of_the_driving_coordinate_is_no_lockup(integrator: td.Adaptive | td.RK4) -> None:
    """A motor torque drives the bundled four-bar's rocker into its folded limit ψ_fold:
    the crank carries on (a Grashof crank-rocker), the rocker reverses against the motor
    and oscillates about the fold.  Reference ψ_fold from the law of cosines."""
    import tomllib

    d = tomllib.loads(td.example_path("fourbar-toggle").read_text(encoding="utf-8"))
    d["operations"] = [{"name": "rock", "coordinate": "D", "theta0": "140 deg",
                        "t_end": "50 ms"}]
    del d["springs"], d["gravity"]
    d["loads"] = {"motor": {"type": "torque", "body": "rocker", "torque": "0.5 N*m"}}
    res = td.simulate(td.model_from_dict(d), integrator=integrator, friction="off")
    psi_fold = math.acos(((0.090 - 0.030) ** 2 - 0.100**2 - 0.060**2) / (2 * 0.100 * 0.060))
    assert res.status == "t_end"
    assert res.theta.max() <= psi_fold + 1e-9
    assert res.theta.max() > psi_fold - 1e-3
    assert any(e.kind == "switch" for e in res.events)
    assert not any(e.kind == "lockup" for e in res.events)
    # RK4 at dt = 0.2 ms: its own truncation error
    assert res.closure_residual_rel < (1e-9 if isinstance(integrator, td.Adaptive) else 1e-7)


def test_run_reports_a_limit_position_not_a_lockup(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """``toggledyn run`` on the motor-driven rocker: no lock-up in the summary, the
    coordinate's limit positions listed as such, the switches counted."""
    import json

    from toggledyn.cli import main

    text = td.example_path("fourbar-toggle").read_text(encoding="utf-8")
    head = text[:text.index("[springs.drive]")].replace(
        'gravity = ["0 m/s^2", "-9.80665 m/s^2"]\n', "")
    model = tmp_path / "rock.toml"
    model.write_text(head + '[loads.motor]\ntype = "torque"\nbody = "rocker"\n'
                     'torque = "0.5 N*m"\n\n[[operations]]\nname = "rock"\ncoordinate = "D"\n'
                     'theta0 = "140 deg"\nt_end = "50 ms"\n', encoding="utf-8")
    assert main(["run", str(model), "--friction", "off", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["status"] == "t_end"
    assert out["lockups"] == []
    psi_fold = math.acos(((0.090 - 0.030) ** 2 - 0.100**2 - 0.060**2) / (2 * 0.100 * 0.060))
    assert any(abs(lp["theta"] - psi_fold) < 1e-6 for lp in out["limit_positions"])
    assert out["coordinate_switches"] >= 1
