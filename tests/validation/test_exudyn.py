"""toggledyn against the independent multibody engine Exudyn (and closed forms).

Exudyn solves the constrained body-coordinate equations M q̈ + Φ_qᵀ λ = f, Φ = 0 with
its implicit trapezoidal rule (TrapezoidalIndex2: Newmark β = 1/4, γ = 1/2, index-2
constraints); toggledyn integrates I(θ) θ'' + C(θ) θ'² = M(θ).  Each test prints its
reference, the measured number and the tolerance.

Without Exudyn the tests are skipped, except on CI (CI=true), where they fail.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

import toggledyn as td

STEP = 1e-5  # s, Exudyn's step for the example comparisons
TOL_ANGLE = 1e-5  # rad
TOL_REACTION = 5e-4  # of each reaction's peak (0.05 %)


def _require_exudyn() -> None:
    try:
        import exudyn  # noqa: F401
    except ImportError as exc:
        if os.environ.get("CI") == "true":
            pytest.fail(f"Exudyn is required on CI (pip install '.[test]'): {exc}")
        pytest.skip(f"Exudyn is not installed: {exc}")


@pytest.fixture(autouse=True)
def _exudyn() -> None:
    _require_exudyn()


def _report(label: str, reference: str, value: float, tol: float, unit: str = "") -> None:
    print(f"\n[{label}] reference: {reference}; measured {value:.3e} {unit}; "
          f"tolerance {tol:.1e} {unit}")


def _single_assembly_examples() -> list[str]:
    from toggledyn.dynamics.coupled import needs_coupled

    out = []
    for n in td.example_names():
        m = td.load_model(n)
        if not needs_coupled(m, m.operation()):
            out.append(n)
    return out


@pytest.mark.parametrize("name", _single_assembly_examples())
def test_example_frictionless_matches_exudyn(name: str) -> None:
    """Every bundled example, frictionless, up to its first stop / impact (or t_end).
    Reference: Exudyn 1.13.6 at step <= 1e-5 s.  Tolerances: every body angle within
    1e-5 rad, every joint reaction within 0.05 % of its peak."""
    from toggledyn.validate import compare

    c = compare(td.load_model(name), step=STEP)
    _report(f"{name} angle", f"Exudyn {c.engine_version} trapezoidal index 2, step "
            f"{c.step_used:.3g} s, to {c.end_reason}", c.max_angle_diff_rad, TOL_ANGLE, "rad")
    _report(f"{name} reactions", "Exudyn joint Lagrange multipliers",
            c.max_reaction_diff_rel, TOL_REACTION, "of peak")
    print(f"[{name}] CG {c.max_cg_diff_m:.2e} m, energy {c.energy_diff_rel:.2e}, "
          f"reactions {c.max_reaction_diff_N:.2e} N (peak {c.reaction_peak_N:.4g} N)")
    assert c.t_end > 0.01  # a real motion was compared
    assert c.max_angle_diff_rad <= TOL_ANGLE
    assert c.max_reaction_diff_rel <= TOL_REACTION
    assert c.energy_diff_rel <= 1e-4


@pytest.mark.parametrize("engine", ["exact", "tabulated"])
def test_richardson_reference_fourbar(engine: str) -> None:
    """Fourbar, frictionless: against the Richardson extrapolation of Exudyn at h and 2h
    (second order) the difference falls far below Exudyn's own error at h.  Tolerances:
    angles 1e-8 rad, reactions 1e-6 of peak; and below a tenth of Exudyn's own error —
    for the exact engine and for the compiled engine `toggledyn run` takes."""
    from toggledyn.validate import compare

    c = compare(td.load_model("fourbar-toggle"), step=STEP, richardson=True, engine=engine)
    assert c.toggledyn_settings["engine"] == ("single-assembly" if engine == "exact"
                                              else "tabulated")
    assert c.exudyn_error_angle_rad is not None
    _report("fourbar richardson angle", "Exudyn Richardson (h, 2h)", c.max_angle_diff_rad,
            1e-8, "rad")
    _report("fourbar richardson reaction", "Exudyn Richardson (h, 2h)",
            c.max_reaction_diff_rel, 1e-6, "of peak")
    print(f"[fourbar] Exudyn's own error at h = {c.step_used:.3g} s: "
          f"{c.exudyn_error_angle_rad:.2e} rad")
    assert c.max_angle_diff_rad <= 1e-8
    assert c.max_reaction_diff_rel <= 1e-6
    assert c.max_angle_diff_rad <= 0.1 * c.exudyn_error_angle_rad


def test_offset_slider_crank_closed_form() -> None:
    """Offset slider-crank (r 40 mm, l 120 mm, e 15 mm) driven by a constant torque.
    Reference: x = r cosθ + sqrt(l² − (r sinθ − e)²) at each engine's own crank angle.
    Tolerances: toggledyn 1e-9 m, Exudyn 1e-8 m (index-2 drift); engines within 1e-6 rad."""
    from toggledyn.validate import cases, compare
    from toggledyn.validate.exudyn_model import ExudynSettings, build

    r, l, e = 0.04, 0.12, 0.015
    mech = cases.offset_slider_crank(r, l, e)
    closed = np.vectorize(lambda th: cases.slider_x(th, r, l, e))
    res = td.simulate(mech, friction="off", integrator=td.Adaptive(rtol=1e-12, atol=1e-14))
    x = build(mech, settings=ExudynSettings(step=STEP)).run(res.t_end)
    d_td = float(np.max(np.abs(res["body.slider.x"] - closed(res["body.crank.angle"]))))
    d_ex = float(np.max(np.abs(x["body.slider.x"] - closed(x["body.crank.angle"]))))
    d_ey = float(np.max(np.abs(x["body.slider.y"] - e)))
    turn = float(res.theta[-1] - res.theta[0])
    _report("slider-crank toggledyn", "closed form x(θ)", d_td, 1e-9, "m")
    _report("slider-crank Exudyn", "closed form x(θ)", d_ex, 1e-8, "m")
    print(f"[slider-crank] crank turned {math.degrees(turn):.1f} deg; Exudyn |y − e| "
          f"{d_ey:.2e} m")
    assert turn > 0.5
    assert d_td <= 1e-9
    assert d_ex <= 1e-8
    assert d_ey <= 1e-8
    c = compare(mech, step=STEP)
    _report("slider-crank engines", "Exudyn", c.max_angle_diff_rad, 1e-6, "rad")
    assert c.max_angle_diff_rad <= 1e-6
    assert c.max_reaction_diff_rel <= TOL_REACTION


def test_compound_pendulum_period() -> None:
    """Compound pendulum released from rest at 120 deg.  Reference: T = 4 sqrt(L_eq/g)
    K(sin(θ0/2)), L_eq = J_O/(m d) (Landau & Lifshitz, Mechanics, §11 Problem 1;
    Thornton & Marion §4.4); the release-to-bottom time is T/4.  Tolerances (relative):
    toggledyn 1e-9; Exudyn at step 1e-4 s 1e-6."""
    from scipy.interpolate import CubicSpline
    from scipy.optimize import brentq

    from toggledyn.validate import cases
    from toggledyn.validate.exudyn_model import ExudynSettings, build

    d, m, J, th0 = 0.2, 0.5, 2e-3, math.radians(120.0)
    mech = cases.compound_pendulum(d, m, J, th0)
    quarter = cases.pendulum_period(d, m, J, th0) / 4
    res = td.simulate(mech, friction="off", integrator=td.Adaptive(rtol=1e-12, atol=1e-14))
    assert res.status == "stop"
    rel_td = abs(res.t_end - quarter) / quarter
    x = build(mech, settings=ExudynSettings(step=1e-4)).run(1.05 * quarter)
    k = int(np.argmax(x.theta < 0))
    t_zero = brentq(CubicSpline(x.t, x.theta), x.t[k - 1], x.t[k])
    rel_ex = abs(t_zero - quarter) / quarter
    _report("pendulum toggledyn", f"T/4 = {quarter:.12f} s (elliptic integral)", rel_td, 1e-9)
    _report("pendulum Exudyn", f"T/4 = {quarter:.12f} s (elliptic integral)", rel_ex, 1e-6)
    # the amplitude matters: the small-angle quarter period is 27 % shorter
    small = 2 * math.pi * math.sqrt((J + m * d * d) / (m * d) / cases.G0) / 4
    assert abs(small - quarter) / quarter > 0.05
    assert rel_td <= 1e-9
    assert rel_ex <= 1e-6


def test_reaction_conventions_by_hand() -> None:
    """Hand-solvable reactions fix both engines' sign conventions.

    (1) Compound pendulum released from rest horizontally (θ0 = 90°): the pin force on the
    body is vertical, F_y = m g (1 − m d²/J_O) (Newton for the CG with the initial angular
    acceleration m g d / J_O).  (2) A lone slider on a horizontal ground guide under
    gravity, pushed by 1 N along the guide and turned by a 0.2 N·m torque: the guide
    pushes the slider up with m g and resists the torque with a −0.2 N·m couple.  toggledyn
    reports the prismatic normal force and moment acting on the slider (+m g, −0.2 N·m);
    the converter maps Exudyn's multipliers to that.  Tolerance 1e-9 relative."""
    from toggledyn.validate import cases
    from toggledyn.validate.exudyn_model import ExudynSettings, build

    d, m, J = 0.2, 0.5, 2e-3
    mech = cases.compound_pendulum(d, m, J, math.radians(90.0))
    Fy = m * cases.G0 * (1 - m * d * d / (J + m * d * d))
    res = td.simulate(mech, friction="off", t_end=1e-4, stops=())
    x = build(mech, settings=ExudynSettings(step=1e-5)).run(1e-4)
    for eng, rx, ry in (("toggledyn", res["reaction.O.x"][0], res["reaction.O.y"][0]),
                        ("Exudyn", x["reaction.O.x"][0], x["reaction.O.y"][0])):
        _report(f"pendulum pin {eng}", f"F_y = m g (1 − m d²/J_O) = {Fy:.9f} N",
                abs(ry - Fy) / Fy, 1e-9)
        assert abs(rx) <= 1e-9 * Fy
        assert abs(ry - Fy) <= 1e-9 * Fy

    mass, tau = 2.0, 0.2
    slider = td.Body("slider", mass, 1e-3, points={"P": (0.0, 0.0)}, pose=(0.3, 0.0, 0.0))
    sm = td.Mechanism(
        "lone-slider", (slider,), (td.Prismatic("g", "ground.O", "slider.P"),),
        ground={"O": (0.0, 0.0)}, gravity=(0.0, -cases.G0),
        forces=(td.Force("push", "slider.P", fx=1.0), td.Torque("turn", "slider", tau)),
        operations=(td.Operation("slide", "g", 0.3, t_end=1e-3),))
    res = td.simulate(sm, friction="off")
    xm = build(sm, settings=ExudynSettings(step=1e-5))
    x = xm.run(1e-3)
    lam = np.asarray(xm.mbs.GetObjectOutput(xm.joint_objects["g"],
                                            xm.exu.OutputVariableType.ForceLocal))
    W = mass * cases.G0
    print(f"\n[lone slider] Exudyn ForceLocal on the slider {lam[:2]} N; toggledyn normal "
          f"{res['reaction.g.normal'][0]:.9f} N, moment {res['reaction.g.moment'][0]:.9f} N*m")
    assert abs(lam[1] - W) <= 1e-9 * W  # Exudyn: the guide pushes the slider up
    for eng, n, mo in (("toggledyn", res["reaction.g.normal"], res["reaction.g.moment"]),
                       ("Exudyn", x["reaction.g.normal"], x["reaction.g.moment"])):
        assert np.max(np.abs(n - W)) <= 1e-9 * W, eng
        assert np.max(np.abs(mo + tau)) <= 1e-9 * tau, eng
    assert abs(res.alpha[0] - 1.0 / mass) <= 1e-12


def test_every_element_type_matches_exudyn() -> None:
    """The fourbar with every kind of force element added — a constant force, a torque
    with reaction, a linear damper, a rotary damper, a preloaded torsion spring, a
    tension-only table spring and a linear spring from a locked body, a torque on the
    locked body — plus a slider-crank driven by its prismatic coordinate.  Reference:
    Exudyn; tolerances as for the examples (1e-5 rad, 0.05 % of peak)."""
    from toggledyn.validate import cases, compare

    every = cases.every_element_fourbar()
    c = compare(every, step=STEP)
    _report("every element", "Exudyn", c.max_angle_diff_rad, TOL_ANGLE, "rad")
    assert c.max_angle_diff_rad <= TOL_ANGLE
    assert c.max_reaction_diff_rel <= TOL_REACTION
    assert c.energy_diff_rel <= 1e-4  # T + V change equal: the dampers dissipate alike

    sc = cases.offset_slider_crank()
    x0 = cases.slider_x(0.3, 0.04, 0.12, 0.015)
    sc = replace(sc, operations=(td.Operation("slide", "guide", x0, t_end=0.03),))
    c = compare(sc, step=STEP)
    _report("prismatic coordinate", "Exudyn", c.max_theta_diff, 1e-8, "m")
    assert c.coordinate_unit == "m"
    assert c.max_theta_diff <= 1e-8
    assert c.max_angle_diff_rad <= TOL_ANGLE
    assert c.max_reaction_diff_rel <= TOL_REACTION


@pytest.mark.parametrize(("name", "tol_angle", "tol_reaction"),
                         [("fourbar-toggle", 2e-4, 1e-3), ("slider-crank-toggle", 1e-4, 1e-3)])
def test_friction_against_exudyn(name: str, tol_angle: float, tol_reaction: float) -> None:
    """With joint friction (mu 0.15): toggledyn's coupled scheme against Exudyn with the
    same Coulomb law applied as loads from its own current Lagrange multipliers.
    Exudyn's friction is only first-order accurate in time (sign switches, no friction
    at the start), so the tolerances are looser, and halving the step must about halve
    the angle difference (convergence to toggledyn, not an offset)."""
    from toggledyn.validate import compare

    mech = td.load_model(name)
    c = compare(mech, friction="coupled", step=STEP)
    c2 = compare(mech, friction="coupled", step=2 * STEP)
    ratio = c2.max_angle_diff_rad / c.max_angle_diff_rad
    _report(f"{name} friction angle", "Exudyn + friction loads", c.max_angle_diff_rad,
            tol_angle, "rad")
    _report(f"{name} friction reactions", "Exudyn + friction loads",
            c.max_reaction_diff_rel, tol_reaction, "of peak")
    print(f"[{name}] angle difference at 2h / at h = {ratio:.2f} (first order: 2); "
          f"friction loss toggledyn {c.toggledyn_energy_drift_rel:.4f}, Exudyn "
          f"{c.exudyn_energy_drift_rel:.4f} of peak kinetic energy")
    assert c.max_angle_diff_rad <= tol_angle
    assert c.max_reaction_diff_rel <= tol_reaction
    assert 1.6 <= ratio <= 2.4
    # friction dissipates a visible share of the energy in both engines, equally
    assert c.toggledyn_energy_drift_rel > 0.05
    assert c.energy_diff_rel <= 1e-4


def _cli(argv: list[str]) -> tuple[int, str]:
    import argparse
    import contextlib
    import io

    from toggledyn.validate.cli import add_validate_arguments, cmd_validate

    parser = argparse.ArgumentParser(prog="toggledyn validate")
    add_validate_arguments(parser)
    args = parser.parse_args(argv)
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = cmd_validate(args)
    return rc, buf.getvalue()


def test_cli_validate_json_plot_and_exit_codes(tmp_path: object) -> None:
    """``toggledyn validate``: JSON with the documented keys, a plot file, exit 0 within
    tolerance and 1 when a tolerance is exceeded; bad input raises ModelError."""
    from pathlib import Path

    plot = Path(str(tmp_path)) / "overlay.png"
    rc, out = _cli(["slider-crank-toggle", "--json", "--plot", str(plot), "--tol-angle",
                    "1e-5", "--tol-reaction", "5e-4"])
    d = json.loads(out)
    assert rc == 0
    assert d["passed"] is True
    for key in ("engine", "engine_version", "max_angle_diff_rad", "max_reaction_diff_rel"):
        assert key in d
    assert d["engine"] == "exudyn"
    assert plot.stat().st_size > 10_000
    rc, out = _cli(["fourbar-toggle", "--tol-angle", "1e-12"])
    assert rc == 1
    assert "EXCEEDED" in out
    assert "angles" in out
    assert "reactions" in out
    rc, out = _cli(["fourbar-toggle", "--t-end", "0.005"])
    assert rc == 0
    assert "5.0000 ms" in out
    with pytest.raises(td.ModelError):
        _cli(["no-such-model"])
    with pytest.raises(td.ModelError):
        _cli(["fourbar-toggle", "--operation", "nope"])
    with pytest.raises(td.ModelError):
        _cli(["fourbar-toggle", "--t-end", "0.002", "--plot",
              str(Path(str(tmp_path)) / "missing" / "p.png")])


def test_import_toggledyn_does_not_import_exudyn() -> None:
    """``import toggledyn`` and ``import toggledyn.validate`` load neither Exudyn nor
    matplotlib (the converter imports Exudyn lazily)."""
    code = ("import sys, toggledyn, toggledyn.validate, toggledyn.validate.cli; "
            "print('exudyn' in sys.modules, 'matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["False", "False"]
