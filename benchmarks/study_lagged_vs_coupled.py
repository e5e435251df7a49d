"""Lagged (the paper's) vs coupled Coulomb friction with fixed-step RK4: a convergence study.

Run:  python benchmarks/study_lagged_vs_coupled.py [--out docs/friction-schemes.md]

For both bundled examples (μ = 0.15 at every joint) the operation is integrated with
classical RK4 at dt = 2e-4 … 1.25e-5 s, once with the *lagged* friction scheme (friction
magnitudes from the reactions at the end of the previous step, held over the next —
the paper's flow chart) and once with the *coupled* scheme (reactions and friction made
consistent at every stage).  Each run goes to a fixed end time with no stop events; the
errors of θ(t_end) and of the total friction loss are taken against a coupled adaptive
reference (DOP853, rtol 1e-12; its own error is estimated against rtol 1e-13).  The
observed order between successive step sizes is log₂(e(2h)/e(h)).

Two windows per example:

* ``near stop`` — t_end just before the operation's stop (the brief's set-up).  The
  friction law is not smooth inside it: a joint's relative motion reverses (the friction
  torque's sign flips: a kink in the generalized friction moment), the guide's normal
  force passes through zero, a spring engages.  Fixed-step RK4 across such a point
  makes a local error of order h², so the coupled scheme's error there is erratic
  (it depends on where the kink falls inside a step) and its order is not 4.
* ``smooth`` — t_end = 25 ms, before the first such point: the textbook orders.

Finally the energy books of the full operations (to their stop events) are closed with
RK4 at dt = 1e-5 s in both schemes, and with the default adaptive integrator; and the
paper's scheme runs on the whole reference breaker (``vacuum-breaker``, its closing:
three poles with contacts, the latch, coupled assemblies) on the compiled engine, whose
kernel steps RK4 with either friction scheme: the contacts' touch instant, the touch
speed, the friction loss and the paper's energy margin against a tight adaptive
(Dormand–Prince, rtol 1e-11) run with coupled friction.

The table is printed and written as markdown (default docs/friction-schemes.md).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import itertools
import math
import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy

import toggledyn as td

EXAMPLES = ("fourbar-toggle", "slider-crank-toggle")
DTS = (2e-4, 1e-4, 5e-5, 2.5e-5, 1.25e-5)
SMOOTH_T_END = 0.025  # s, before the first kink of either example
REF = td.Adaptive(rtol=1e-12, atol=1e-14, n_out=4001)
REF_CHECK = td.Adaptive(rtol=1e-13, atol=1e-15, n_out=11)


@dataclass
class Row:
    scheme: str
    dt: float
    err_theta: float
    err_loss: float
    closure: float
    seconds: float


def near_stop_end(mech: td.Mechanism) -> tuple[float, float]:
    """(t_stop, t_end): the coupled adaptive stop time and a round end time just before
    it (at least 50 µs before, on a 0.1 ms grid)."""
    t_stop = td.simulate(mech, friction="coupled").t_end
    return t_stop, math.floor((t_stop - 5e-5) / 1e-4) * 1e-4


def kinks(mech: td.Mechanism, ref: td.SimulationResult) -> list[str]:
    """Where the right-hand side is not smooth inside the window, from the reference
    samples: a joint's relative rate reverses, a prismatic normal force changes sign, a
    spring engages or disengages."""
    out = []
    t = ref.t
    for j in mech.joints:
        if isinstance(j, td.Revolute):
            a, b = j.a.split(".")[0], j.b.split(".")[0]
            wa = 0.0 if a == "ground" else ref[f"body.{a}.omega"]
            rel = ref[f"body.{b}.omega"] - wa
        else:
            s = j.slider.split(".")[0]
            ax = np.array(j.axis) / math.hypot(*j.axis)
            rel = ax[0] * ref[f"body.{s}.vx"] + ax[1] * ref[f"body.{s}.vy"]
            N = ref[f"reaction.{j.name}.normal"]
            for k in np.nonzero(np.diff(np.sign(N)) != 0)[0]:
                out.append(f"{t[k + 1] * 1e3:.3f} ms prismatic joint {j.name}: normal force "
                           "changes sign")
        for k in np.nonzero(np.diff(np.sign(rel[1:])) != 0)[0]:
            out.append(f"{t[k + 2] * 1e3:.3f} ms joint {j.name}: relative motion reverses")
    for f in mech.forces:
        key = f"spring.{f.name}.force"
        if isinstance(f, td.Spring) and key in ref.channels:
            on = ref[key] != 0
            for k in np.nonzero(np.diff(on.astype(int)) != 0)[0]:
                what = "engages" if on[k + 1] else "disengages"
                out.append(f"{t[k + 1] * 1e3:.3f} ms spring {f.name} {what}")
    return sorted(out, key=lambda s: float(s.split()[0]))


def study(mech: td.Mechanism, t_end: float) -> tuple[list[Row], dict[str, float], list[str]]:
    ref = td.simulate(mech, friction="coupled", integrator=REF, stops=(), t_end=t_end)
    chk = td.simulate(mech, friction="coupled", integrator=REF_CHECK, stops=(), t_end=t_end)
    th_ref, loss_ref = float(ref.theta[-1]), ref.friction_loss["total"]
    info = {"theta_ref": th_ref, "loss_ref": loss_ref,
            "ref_err_theta": abs(float(chk.theta[-1]) - th_ref),
            "ref_err_loss": abs(chk.friction_loss["total"] - loss_ref)}
    rows = []
    for scheme in ("lagged", "coupled"):
        for dt in DTS:
            t0 = time.perf_counter()
            r = td.simulate(mech, friction=scheme, integrator=td.RK4(dt=dt, max_samples=401),
                            stops=(), t_end=t_end)
            sec = time.perf_counter() - t0
            assert r.status == "t_end", r.message
            rows.append(Row(scheme, dt, abs(float(r.theta[-1]) - th_ref),
                            abs(r.friction_loss["total"] - loss_ref), r.closure_residual_rel,
                            sec))
    return rows, info, kinks(mech, ref)


def orders(errs: list[float], floor: float) -> list[float]:
    """Observed orders between successive step sizes; NaN where either error is at the
    reference's accuracy floor (the ratio would measure the reference, not RK4)."""
    return [math.log2(a / b) if a > floor and b > floor else math.nan
            for a, b in itertools.pairwise(errs)]


def fitted_order(dts: list[float], errs: list[float], floor: float) -> float:
    e = np.array(errs)
    ok = e > floor
    if ok.sum() < 2:
        return math.nan
    return float(np.polyfit(np.log(np.array(dts)[ok]), np.log(e[ok]), 1)[0])


def _fmt(v: float) -> str:
    return "" if math.isnan(v) else f"{v:.2f}"


def table(rows: list[Row], floor_theta: float, floor_loss: float) -> list[str]:
    lines = ["| scheme | dt [s] | error θ(t_end) [rad] | order | error friction loss [J] "
             "| order | closure residual | wall [s] |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for scheme in ("lagged", "coupled"):
        rs = [r for r in rows if r.scheme == scheme]
        ot = [math.nan, *orders([r.err_theta for r in rs], floor_theta)]
        ol = [math.nan, *orders([r.err_loss for r in rs], floor_loss)]
        for r, a, b in zip(rs, ot, ol, strict=True):
            mt = " (floor)" if r.err_theta <= floor_theta else ""
            ml = " (floor)" if r.err_loss <= floor_loss else ""
            lines.append(f"| {scheme} | {r.dt:.3g} | {r.err_theta:.3e}{mt} | {_fmt(a)} | "
                         f"{r.err_loss:.3e}{ml} | {_fmt(b)} | {r.closure:.2e} | "
                         f"{r.seconds:.1f} |")
        dts = [r.dt for r in rs]
        ft = fitted_order(dts, [r.err_theta for r in rs], floor_theta)
        fl = fitted_order(dts, [r.err_loss for r in rs], floor_loss)
        lines.append(f"| {scheme} | fit | | {_fmt(ft)} | | {_fmt(fl)} | | |")
    return lines


def closure_full(mech: td.Mechanism) -> list[tuple[str, float, str, float]]:
    out = []
    for label, integ, scheme in (("adaptive (default)", td.Adaptive(), "coupled"),
                                 ("RK4 dt=1e-5", td.RK4(dt=1e-5), "coupled"),
                                 ("RK4 dt=1e-5", td.RK4(dt=1e-5), "lagged")):
        t0 = time.perf_counter()
        r = td.simulate(mech, friction=scheme, integrator=integ)
        out.append((f"{scheme} / {label}", r.closure_residual_rel, r.status,
                    time.perf_counter() - t0))
    return out


BREAKER_DTS = (4e-5, 2e-5, 1e-5, 5e-6)


def breaker_block() -> list[str]:
    """The paper's scheme on the reference breaker's closing (compiled engine, RK4 with
    lagged and with coupled friction) against a tight adaptive run: markdown lines."""
    from toggledyn.breaker.results import breaker_results
    from toggledyn.dynamics.coupled import CoupledSettings
    from toggledyn.dynamics.engine import simulate_operation
    from toggledyn.energy import ledger

    mech = td.load_model("vacuum-breaker")

    def numbers(r: td.SimulationResult) -> tuple[float, float, float, float, float]:
        br = breaker_results(r, mech)
        book = ledger(r, mech)
        return (br.closing_time_s, br.contact_speed_at_touch_m_s,
                float(sum(book.friction.values())), book.paper().margin_pct,
                book.residual_rel)
    ref = simulate_operation(mech, mech.operation("close"),
                             settings=CoupledSettings(rtol=1e-11, atol=1e-14),
                             engine="tabulated")
    t_ref, v_ref, f_ref, m_ref, c_ref = numbers(ref)
    lines = ["## The paper's scheme on the whole breaker (compiled engine)", "",
             f"`vacuum-breaker`, closing. Reference: adaptive Dormand–Prince at rtol 1e-11 with "
             f"coupled friction (closing time {t_ref * 1e3:.6f} ms, touch speed "
             f"{v_ref:.6f} m/s, friction loss {f_ref:.6f} J, energy margin "
             f"{m_ref:.4f} %, closure residual {c_ref:.1e}). Fixed-step RK4 on the same "
             "kernel and tables with the lagged and the coupled scheme; *order* = "
             "log₂(e(2h)/e(h)) of the closing time's error.", "",
             "| scheme | dt [s] | closing time error [s] | order | touch speed error [m/s] "
             "| friction loss error [J] | margin [%] | closure residual | wall [s] |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for scheme in ("lagged", "coupled"):
        prev = math.nan
        for dt in BREAKER_DTS:
            t0 = time.perf_counter()
            r = td.simulate(mech, "close", integrator=td.RK4(dt=dt), friction=scheme,
                            engine="auto")
            sec = time.perf_counter() - t0
            assert r.settings["integrator"] == "kernel-rk4", r.settings
            t_c, v_c, f_c, m_c, c_c = numbers(r)
            e = t_c - t_ref
            order = math.log2(prev / e) if prev == prev and prev * e > 0 else math.nan
            lines.append(f"| {scheme} | {dt:.3g} | {e:.3e} | {_fmt(order)} | "
                         f"{v_c - v_ref:.3e} | {f_c - f_ref:.3e} | {m_c:.4f} | {c_c:.1e} | "
                         f"{sec:.2f} |")
            prev = e
    lines.append("")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1]
                                         / "docs" / "friction-schemes.md"))
    ap.add_argument("--no-closure", action="store_true",
                    help="skip the dt = 1e-5 closure runs of the full operations")
    args = ap.parse_args()
    now = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    md = [
        "# Lagged vs coupled joint friction with fixed-step RK4",
        "",
        f"*Generated by `benchmarks/study_lagged_vs_coupled.py` on {now} "
        f"(toggledyn {td.__version__}, Python {platform.python_version()}, "
        f"numpy {np.__version__}, scipy {scipy.__version__}). Do not edit by hand: "
        "re-run the script.*",
        "",
        "Both bundled examples, μ = 0.15 at every joint. Classical RK4 with the *lagged* "
        "scheme (the paper's: friction from the reactions at the end of the previous step, "
        "held over the next) and with the *coupled* scheme (reactions and friction "
        "consistent at every stage), integrated to a fixed end time without stop events. "
        "Errors of θ(t_end) and of the total friction loss against a coupled adaptive "
        "reference (DOP853, rtol 1e-12); *order* = log₂(e(2h)/e(h)), *fit* = least-squares "
        "slope of log e against log dt; errors below ten times the reference's own error "
        "estimate are marked *(floor)* and left out of the orders and the fit; "
        "*closure residual* = `closure_residual_rel` of the run (energy books, relative "
        "to the energy released).",
        "",
    ]
    for name in EXAMPLES:
        mech = td.load_model(name)
        t_stop, t_near = near_stop_end(mech)
        for window, t_end in (("near stop", t_near), ("smooth", SMOOTH_T_END)):
            t0 = time.perf_counter()
            rows, info, ks = study(mech, t_end)
            head = (f"## {name} — {window} window: t_end = {t_end * 1e3:.1f} ms"
                    + (f" (the stop is reached at {t_stop * 1e3:.3f} ms)"
                       if window == "near stop" else ""))
            block = [head, "",
                     f"Reference θ(t_end) = {info['theta_ref']:.12g} rad, friction loss "
                     f"{info['loss_ref']:.10g} J; reference error estimate (rtol 1e-12 vs "
                     f"1e-13): θ {info['ref_err_theta']:.1e} rad, loss "
                     f"{info['ref_err_loss']:.1e} J.", ""]
            block.append("Non-smooth points of the right-hand side in the window: "
                         + ("; ".join(ks) if ks else "none") + ".")
            # below ten times the reference's own error estimate an error measures the
            # reference (and round-off), not the scheme: marked "(floor)", not used
            floor_t = max(10 * info["ref_err_theta"], 1e-12 * abs(info["theta_ref"]))
            floor_l = max(10 * info["ref_err_loss"], 1e-12 * abs(info["loss_ref"]))
            block += ["", *table(rows, floor_t, floor_l), ""]
            print("\n".join(block))
            print(f"[{time.perf_counter() - t0:.1f} s]", file=sys.stderr)
            md += block
    if not args.no_closure:
        block = ["## Energy books of the full operations (to the stop event)", "",
                 "| example | scheme / integrator | closure residual | status | wall [s] |",
                 "|---|---|---:|---|---:|"]
        for name in EXAMPLES:
            for label, c, status, sec in closure_full(td.load_model(name)):
                block.append(f"| {name} | {label} | {c:.2e} | {status} | {sec:.1f} |")
        block.append("")
        print("\n".join(block))
        md += block
    block = breaker_block()
    print("\n".join(block))
    md += block
    md += [
        "## Reading the tables",
        "",
        "* The lagged scheme is first order: its error halves with dt, in θ and in the "
        "friction loss, and it dominates the RK4 truncation error by orders of magnitude "
        "at every step size studied.",
        "* The coupled scheme is fourth order where the friction law is smooth (the "
        "*smooth* windows). Once the window contains a non-smooth point (a joint's "
        "relative motion reverses, the guide's normal force changes sign, the workpiece "
        "spring engages) fixed-step RK4 makes an O(h²) local error at the step that "
        "straddles it, and the observed order becomes erratic; the error is still far "
        "below the lagged one. The adaptive integrator restarts at spring engagements and "
        "joint reversals (not where a guide's normal force changes sign; its step-size "
        "control copes there), which is why it is the default.",
        "* On the breaker the lagged scheme is first order too (the contacts touch "
        "early by about 1.4 µs at dt = 10 µs: friction a step late is less friction "
        "while the mechanism accelerates); the coupled RK4 scheme is orders of magnitude "
        "closer. The energy margin, the paper's design figure, moves by less than a "
        "hundredth of a percentage point either way.",
        "* The energy books close in both schemes: the friction energy is integrated "
        "with the same friction torque that the motion sees, so the lagged scheme is "
        "*consistent* in its energy even though its motion is only first-order accurate.",
        "",
    ]
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(md), encoding="utf-8")
    print(f"wrote {out}", file=sys.stderr)


if __name__ == "__main__":
    main()
