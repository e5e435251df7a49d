"""Run every comparison of toggledyn with Exudyn and the closed forms; write the report.

Run from the repository root:

    python docs/validation.py [--out docs/validation-report.md]

Every number in the report is computed by this script (nothing is typed by hand):
the bundled examples against Exudyn (frictionless, at a 1e-5 s step and against a
Richardson reference; with joint friction at three steps), the closed-form offset
slider-crank, the large-amplitude compound pendulum period, and a model that uses every
kind of force element.  It takes one to two minutes on two cores.
"""

from __future__ import annotations

import argparse
import math
import platform
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import scipy

import toggledyn as td
from toggledyn.dynamics.coupled import needs_coupled
from toggledyn.validate import cases, compare, exudyn_version
from toggledyn.validate.exudyn_model import ExudynSettings, build

STEP = 1e-5  # s
TOL_ANGLE = 1e-5  # rad
TOL_REACTION = 5e-4  # of peak
FRICTION_STEPS = (2e-5, 1e-5, 5e-6)
#: toggledyn's side of sections 1 and 2: the exact single-assembly engine and the
#: compiled engine `toggledyn run` takes by default
ENGINES = ("exact", "tabulated")




def _one_assembly_examples() -> list[str]:
    """The bundled examples the Exudyn builder models (one assembly, no compliant
    contacts); the breaker is validated against the coupled and single-assembly engines
    instead (tests/validation/test_coupled.py, test_one_result.py)."""
    out = []
    for name in td.example_names():
        mech = td.load_model(name)
        if not needs_coupled(mech, mech.operations[0]):
            out.append(name)
    return out

def _e(v: float | None, digits: int = 2) -> str:
    return "–" if v is None else f"{v:.{digits}e}"


def _ok(flag: bool) -> str:
    return "yes" if flag else "**NO**"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return [*out, ""]


def examples_frictionless(lines: list[str]) -> None:
    lines += ["## 1. Bundled examples, frictionless, Exudyn step 1e-5 s", "",
              f"Tolerances (the test suite's): every body angle within {TOL_ANGLE:g} rad, "
              f"every joint reaction within {TOL_REACTION * 100:g} % of its peak.  Each run "
              "ends at the operation's first stop condition or hard-stop impact (Exudyn "
              "models neither).  Energy: max |ΔE_toggledyn − ΔE_Exudyn| / max kinetic "
              "energy, ΔE the change of T + V since the start.", ""]
    rows, joints = [], []
    for name, eng in [(n, e) for n in _one_assembly_examples() for e in ENGINES]:
        c = compare(td.load_model(name), step=STEP, engine=eng)
        rows.append([name, c.toggledyn_settings["engine"], c.operation, c.end_reason,
                     f"{c.t_end * 1e3:.3f}",
                     f"{c.step_used:.3e} ({c.n_steps})", _e(c.max_angle_diff_rad),
                     _e(c.max_cg_diff_m), _e(c.max_reaction_diff_N),
                     _e(c.max_reaction_diff_rel), _e(c.energy_diff_rel),
                     _e(c.exudyn_energy_drift_rel), f"{c.toggledyn_time_s:.3f}",
                     f"{c.exudyn_time_s:.3f}", _ok(c.within(TOL_ANGLE, TOL_REACTION))])
        if eng != "exact":  # the per-joint table is the exact engine's
            continue
        for ch in c.channels:
            if ch.kind in ("reaction", "moment"):
                joints.append([name, ch.name, ch.unit, _e(ch.max_abs), f"{ch.peak:.4g}",
                               _e(ch.rel)])
    lines += _table(["model", "toggledyn engine", "operation", "ends at", "t_end [ms]",
                     "Exudyn step [s] (steps)",
                     "max angle diff [rad]", "max CG diff [m]", "max reaction diff [N]",
                     "reaction diff / peak", "energy diff", "Exudyn energy drift",
                     "toggledyn [s]", "Exudyn [s]", "within tolerance"], rows)
    lines += ["Per joint (revolute: magnitude of the vector difference; prismatic: normal "
              "force and moment, toggledyn's convention):", ""]
    lines += _table(["model", "reaction", "unit", "max diff", "peak", "diff / peak"], joints)


def examples_richardson(lines: list[str]) -> None:
    lines += ["## 2. Against a Richardson reference", "",
              "Exudyn at h and 2h (h ≤ 1e-5 s); the trapezoidal rule is of second order, so "
              "x_ref = x_h + (x_h − x_2h)/3.  'Exudyn's own error' is |x_h − x_ref|: "
              "toggledyn's difference from the reference lying far below it shows the "
              "remaining difference in section 1 is Exudyn's time-discretization error.", ""]
    rows = []
    for name, eng in [(n, e) for n in _one_assembly_examples() for e in ENGINES]:
        c = compare(td.load_model(name), step=STEP, richardson=True, engine=eng)
        rows.append([name, c.toggledyn_settings["engine"], f"{c.step_used:.3e}",
                     _e(c.max_angle_diff_rad),
                     _e(c.exudyn_error_angle_rad), _e(c.max_reaction_diff_rel),
                     _e(c.exudyn_error_reaction_rel), _e(c.max_cg_diff_m),
                     _e(c.energy_diff_rel)])
    lines += _table(["model", "toggledyn engine", "h [s]", "toggledyn − ref: angle [rad]",
                     "Exudyn's own error: angle [rad]", "toggledyn − ref: reaction / peak",
                     "Exudyn's own error: reaction / peak", "CG [m]", "energy"], rows)


def friction(lines: list[str]) -> None:
    lines += [
        "## 3. With joint friction (μ = 0.15)", "",
        "toggledyn: the coupled scheme (friction consistent with the reactions at every "
        "evaluation).  Exudyn has no reaction-dependent pin friction, so the converter adds "
        "it as loads with user functions: at every revolute joint a torque μ r_pin |λ| + "
        "c ω_rel opposing the relative rotation on both bodies, at every prismatic joint a "
        "force μ max(|N|, 2|M|/length) + c v_rel along the guide; λ are Exudyn's own "
        "Lagrange multipliers of the joint, read from the current Newton iterate "
        "('implicit': consistent at convergence) or from the end of the previous step "
        "('lagged').  Reaction differences exclude the start sample and the samples next "
        "to a reversal of a joint's relative motion (there the friction torque jumps by "
        "2 μ r |R| within one sample interval, and at t = 0 Exudyn's sign(ω_rel) = 0 gives "
        "no friction while toggledyn applies it in the direction of the impending "
        "motion).", ""]
    rows = []
    for name in _one_assembly_examples():
        mech = td.load_model(name)
        prev = None
        for h in FRICTION_STEPS:
            c = compare(mech, step=h, friction="coupled")
            ratio = "" if prev is None else f"{prev / c.max_angle_diff_rad:.2f}"
            prev = c.max_angle_diff_rad
            rows.append([name, "implicit", f"{h:g}", f"{c.t_end * 1e3:.3f}",
                         _e(c.max_angle_diff_rad), ratio, _e(c.max_reaction_diff_rel),
                         _e(c.energy_diff_rel), f"{c.toggledyn_energy_drift_rel:.4f}",
                         f"{c.exudyn_energy_drift_rel:.4f}", f"{c.toggledyn_time_s:.2f}",
                         f"{c.exudyn_time_s:.2f}"])
        c = compare(mech, step=STEP, friction="coupled", exudyn_friction="lagged")
        rows.append([name, "lagged", f"{STEP:g}", f"{c.t_end * 1e3:.3f}",
                     _e(c.max_angle_diff_rad), "", _e(c.max_reaction_diff_rel),
                     _e(c.energy_diff_rel), f"{c.toggledyn_energy_drift_rel:.4f}",
                     f"{c.exudyn_energy_drift_rel:.4f}", f"{c.toggledyn_time_s:.2f}",
                     f"{c.exudyn_time_s:.2f}"])
    lines += _table(["model", "Exudyn friction", "step [s]", "t_end [ms]",
                     "max angle diff [rad]", "ratio to previous step",
                     "reaction diff / peak", "energy diff", "friction loss / max T: toggledyn",
                     "Exudyn", "toggledyn [s]", "Exudyn [s]"], rows)
    lines += [
        "What this proves: with the same friction law, toggledyn's treatment of friction "
        "inside the one-degree-of-freedom equation — the friction torques mapped to the "
        "generalized moment through the relative-rotation coefficients, made consistent "
        "with the reactions they depend on, with their signs following each joint's "
        "relative motion — gives the same motion, reactions and friction loss as a "
        "body-coordinate model that applies the torques as external loads computed from "
        "its own Lagrange multipliers.  The difference halves with the step (first order: "
        "Exudyn's friction switches sign within a step and starts one step late), i.e. the "
        "engines converge to the same solution.", "",
        "What it does not prove: that the friction law itself is right (μ r_pin |R| at pins, "
        "the edge-load model μ max(|N|, 2|M|/length) of a guide, no pin-radius geometry "
        "effects) — both engines use the same law, written twice; nor toggledyn's static "
        "friction, stick and stall/restart logic (Exudyn here has no static friction: a "
        "joint at rest has none), nor friction locking near a toggle.  Those need tests "
        "against measurements or hand calculations.", ""]


def closed_forms(lines: list[str]) -> None:
    lines += ["## 4. Closed-form and textbook cases", ""]
    r, l, e = 0.04, 0.12, 0.015
    mech = cases.offset_slider_crank(r, l, e)
    closed = np.vectorize(lambda th: cases.slider_x(th, r, l, e))
    t0 = time.perf_counter()
    res = td.simulate(mech, friction="off", integrator=td.Adaptive(rtol=1e-12, atol=1e-14))
    t_td = time.perf_counter() - t0
    x = build(mech, settings=ExudynSettings(step=STEP)).run(res.t_end)
    d_td = float(np.max(np.abs(res["body.slider.x"] - closed(res["body.crank.angle"]))))
    d_ex = float(np.max(np.abs(x["body.slider.x"] - closed(x["body.crank.angle"]))))
    c = compare(mech, step=STEP)
    lines += [f"### Offset slider-crank (r = {r * 1e3:g} mm, l = {l * 1e3:g} mm, "
              f"e = {e * 1e3:g} mm), constant crank torque", "",
              "Reference: loop closure x(θ) = r cosθ + sqrt(l² − (r sinθ − e)²), evaluated "
              "at each engine's own crank angle over the motion "
              f"(crank turns {math.degrees(res.theta[-1] - res.theta[0]):.1f}° in "
              f"{res.t_end * 1e3:g} ms).", ""]
    lines += _table(["engine", "max abs(x − x(θ)) [m]", "tolerance [m]", "within", "time [s]"], [
        ["toggledyn", _e(d_td), "1e-09", _ok(d_td <= 1e-9), f"{t_td:.3f}"],
        [f"Exudyn (step {x.step:.3g} s)", _e(d_ex), "1e-08", _ok(d_ex <= 1e-8),
         f"{x.wall_time_s:.3f}"]])
    lines += [f"Engines against each other: angle {_e(c.max_angle_diff_rad)} rad, reactions "
              f"{_e(c.max_reaction_diff_rel)} of peak.", ""]

    d, m, J, th0 = 0.2, 0.5, 2e-3, math.radians(120.0)
    pm = cases.compound_pendulum(d, m, J, th0)
    quarter = cases.pendulum_period(d, m, J, th0) / 4
    res = td.simulate(pm, friction="off", integrator=td.Adaptive(rtol=1e-12, atol=1e-14))
    from scipy.interpolate import CubicSpline
    from scipy.optimize import brentq

    rows = [["toggledyn (adaptive, rtol 1e-12)", f"{res.t_end:.12f}",
             _e(abs(res.t_end - quarter) / quarter), "1e-09",
             _ok(abs(res.t_end - quarter) / quarter <= 1e-9)]]
    tz = {}
    for h in (1e-4, 5e-5):
        x = build(pm, settings=ExudynSettings(step=h)).run(1.05 * quarter)
        k = int(np.argmax(x.theta < 0))
        tz[h] = brentq(CubicSpline(x.t, x.theta), x.t[k - 1], x.t[k])
        rel = abs(tz[h] - quarter) / quarter
        rows.append([f"Exudyn step {h:g} s", f"{tz[h]:.12f}", _e(rel), "1e-06", _ok(rel <= 1e-6)])
    rich = tz[5e-5] + (tz[5e-5] - tz[1e-4]) / 3
    rows.append(["Exudyn Richardson (1e-4, 5e-5)", f"{rich:.12f}",
                 _e(abs(rich - quarter) / quarter), "", ""])
    small = 2 * math.pi * math.sqrt((J + m * d * d) / (m * d) / cases.G0) / 4
    lines += [f"### Compound pendulum, released from rest at {math.degrees(th0):g}°", "",
              f"d = {d} m, m = {m} kg, J_cg = {J} kg·m²; reference T/4 = sqrt(L_eq/g) "
              "K(sin²(θ₀/2)) with L_eq = J_O/(m d) (Landau & Lifshitz, *Mechanics*, §11 "
              "Problem 1; Thornton & Marion, *Classical Dynamics*, §4.4) = "
              f"{quarter:.12f} s (the small-angle value {small:.6f} s is "
              f"{(1 - small / quarter) * 100:.1f} % shorter).", ""]
    lines += _table(["engine", "release-to-bottom time [s]", "relative error", "tolerance",
                     "within"], rows)


def every_element(lines: list[str]) -> None:
    every = cases.every_element_fourbar()
    c = compare(every, step=STEP)
    sc = cases.offset_slider_crank()
    sc = replace(sc, operations=(td.Operation(
        "slide", "guide", cases.slider_x(0.3, 0.04, 0.12, 0.015), t_end=0.03),))
    c2 = compare(sc, step=STEP)
    lines += ["## 5. Every element type", "",
              "The fourbar with a constant force, a torque with reaction, a linear damper, a "
              "rotary damper, a preloaded torsion spring, a tension-only table spring and a "
              "linear spring anchored on a locked body, and a torque on the locked body; and "
              "the offset slider-crank driven by its prismatic coordinate (θ in m).", ""]
    lines += _table(["model", "max angle diff [rad]", "max θ diff", "reaction diff / peak",
                     "energy diff", "within tolerance"], [
        ["fourbar + every element", _e(c.max_angle_diff_rad), _e(c.max_theta_diff),
         _e(c.max_reaction_diff_rel), _e(c.energy_diff_rel),
         _ok(c.within(TOL_ANGLE, TOL_REACTION))],
        ["slider-crank, prismatic coordinate", _e(c2.max_angle_diff_rad),
         f"{c2.max_theta_diff:.2e} m", _e(c2.max_reaction_diff_rel), _e(c2.energy_diff_rel),
         _ok(c2.within(TOL_ANGLE, TOL_REACTION))]])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(Path(__file__).with_name("validation-report.md")))
    args = ap.parse_args()
    ver = exudyn_version()
    if ver is None:
        sys.exit("docs/validation.py needs Exudyn: pip install '.[validate]'")
    t0 = time.perf_counter()
    xs = ExudynSettings()
    lines = [
        "# Validation of toggledyn against Exudyn", "",
        "*Generated by `python docs/validation.py`; do not edit by hand.*", "",
        "toggledyn integrates the generalized equation of motion I(θ) θ'' + C(θ) θ'² = M(θ) "
        "with kinematic coefficients from the constraint Jacobian.  Exudyn solves the full "
        "constrained body-coordinate system M q̈ + Φ_qᵀ λ = f, Φ(q) = 0 — a different "
        "formulation, written by others — from the same model description "
        "(`toggledyn.validate.exudyn_model`); both start from toggledyn's assembled "
        "configuration and resolved spring free lengths.", "",
        "## Environment and settings", "",
        f"* toggledyn {td.__version__}; Exudyn {ver}; Python {platform.python_version()}; "
        f"numpy {np.__version__}; scipy {scipy.__version__}; {platform.machine()} "
        f"{platform.system()}",
        "* toggledyn: rtol 1e-12, atol 1e-14, 401 output samples (the comparison points); "
        "engine `exact` = the single-assembly engine (`Adaptive`, scipy DOP853, a position "
        "solve at every evaluation), `tabulated` = the compiled engine `toggledyn run` takes "
        "by default (tables of the exact kinematics, the compiled Dormand–Prince kernel, "
        "channels recorded by the kernel from the tables; sections 1 and 2). Sections 3–5 use "
        "the exact engine.",
        "* Exudyn: `DynamicSolverType.TrapezoidalIndex2` (Newmark β = 1/4, γ = 1/2, "
        "constraints reduced to index 2), fixed step ≤ the stated step so that every "
        f"toggledyn sample is an Exudyn step; full Newton (modified Newton off), relative "
        f"and absolute tolerance {xs.newton_rtol:g}; initial accelerations computed; "
        "reactions from the joints' Lagrange multipliers (revolute: "
        "`SensorObject(OutputVariableType.Force)`, prismatic: the algebraic coordinates).",
        "* Reaction conventions: revolute = force on body b from body a (global x, y, N); "
        "prismatic = normal force (along the guide normal) and couple on the slider "
        "from the guide.", ""]
    examples_frictionless(lines)
    examples_richardson(lines)
    friction(lines)
    closed_forms(lines)
    every_element(lines)
    lines += [f"*Total run time of this script: {time.perf_counter() - t0:.1f} s.*", ""]
    Path(args.out).write_text("\n".join(lines), encoding="utf-8")
    print(f"wrote {args.out} ({time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
    main()
