"""The ``toggledyn validate`` command: toggledyn against Exudyn on one operation.

Registered by the main CLI as ``toggledyn validate MODEL [--operation NAME] [--step S]
[--t-end T] [--plot FILE.png] [--json] [--tol-angle RAD] [--tol-reaction REL]``.
Exit status 0 when every stated tolerance holds, 1 when one is exceeded; input errors
raise :class:`toggledyn.errors.ToggledynError` (the main CLI prints them, status 2).
"""

from __future__ import annotations

import argparse
from typing import Any

from toggledyn import cli_options as opt
from toggledyn.errors import MissingExtraError, OptionError
from toggledyn.text import dumps_json

#: Exudyn's time step, s: (smallest, largest)
STEP_RANGE = (1e-7, 1e-2)
#: Most Exudyn steps over the compared motion
MAX_STEPS = 1_000_000
_positive = opt.number(0.0, None, lo_open=True, what="a positive number")


def add_validate_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``validate`` command's arguments to ``parser``."""
    parser.add_argument("model", help="model file (.toml) or bundled example name")
    parser.add_argument("--operation", "-o", default=None,
                        help="operation name (default: the first)")
    parser.add_argument("--step", type=opt.quantity("time", *STEP_RANGE), default=1e-5,
                        metavar="S",
                        help="Exudyn time step, s or with a unit (default 1e-5; the largest "
                        "step <= S that hits every comparison sample is used; 0.1 us … 10 ms)")
    parser.add_argument("--t-end", type=opt.quantity("time", opt.MIN_T_END_S,
                                                     opt.MAX_T_END_S), default=None, metavar="T",
                        help="end time in s (default: the operation's first stop, impact "
                        "or t_end; with --t-end the stop conditions are ignored)")
    parser.add_argument("--friction", choices=("off", "coupled"), default="off",
                        help="off (default): both engines frictionless; coupled: "
                        "toggledyn's coupled joint friction against the same Coulomb law "
                        "applied in Exudyn from its own Lagrange multipliers")
    parser.add_argument("--richardson", action="store_true",
                        help="also run Exudyn at twice the step and compare against the "
                        "Richardson-extrapolated reference")
    lo, hi = opt.RTOL_RANGE
    parser.add_argument("--rtol", type=opt.number(lo, hi, lo_open=True, what="a tolerance"),
                        default=1e-12, help="toggledyn's adaptive relative tolerance "
                        f"(default 1e-12; in ({lo:g}, {hi:g}])")
    parser.add_argument("--engine", choices=("auto", "exact", "tabulated"), default="auto",
                        help="toggledyn's side: auto (default, the engine `toggledyn run` "
                             "takes), exact (a position solve at every evaluation) or "
                             "tabulated (the compiled engine)")
    parser.add_argument("--plot", metavar="FILE.png", default=None,
                        help="write an overlay plot of both engines")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.add_argument("--tol-angle", type=opt.quantity("angle", 0.0, None, lo_open=True),
                        default=None, metavar="RAD",
                        help="fail (exit 1) when an angle differs by more than RAD (rad, or "
                        "with a unit: '0.01 deg')")
    parser.add_argument("--tol-reaction", type=_positive, default=None, metavar="REL",
                        help="fail (exit 1) when a joint reaction differs by more than "
                        "REL times its peak")


def _fmt_tol(value: float, tol: float | None) -> str:
    if tol is None:
        return ""
    return f"   [tolerance {tol:.3g}: {'ok' if value <= tol else 'EXCEEDED'}]"


def cmd_validate(args: argparse.Namespace) -> int:
    """Compare toggledyn with the Exudyn multibody engine on one operation."""
    from toggledyn.validate.compare import compare, exudyn_available

    if not exudyn_available():
        raise MissingExtraError("toggledyn validate needs Exudyn, which is not installed: "
                                'pip install "toggledyn[validate]"')
    if args.t_end is not None and args.t_end < 10 * args.step:
        raise OptionError(f"--t-end {opt.fmt_quantity(args.t_end, 'time')} is shorter than "
                          f"10 Exudyn steps of {opt.fmt_quantity(args.step, 'time')}: give a "
                          "longer --t-end or a smaller --step")
    if args.t_end is not None and args.t_end / args.step > MAX_STEPS:
        raise OptionError(f"--step {opt.fmt_quantity(args.step, 'time')} makes "
                          f"{args.t_end / args.step:,.0f} Exudyn steps over --t-end "
                          f"{opt.fmt_quantity(args.t_end, 'time')}; at most {MAX_STEPS:,}: "
                          "give a larger --step or a shorter --t-end")
    from toggledyn.cli import load_model_arg
    opt.check_output_file(args.plot, "--plot", opt.PLOT_FORMATS)
    if args.plot is not None:
        opt.require_extra("plot", "--plot")
    mech = load_model_arg(args.model, args.operation)
    op = mech.operation(args.operation)
    c = compare(mech, op, step=args.step, t_end=args.t_end, friction=args.friction,
                richardson=args.richardson, rtol=args.rtol, engine=args.engine)
    passed = c.within(args.tol_angle, args.tol_reaction)
    if args.plot:
        from toggledyn.validate.plots import save_comparison_plot

        save_comparison_plot(c, args.plot)
    if args.json:
        d: dict[str, Any] = c.as_dict()
        d["tolerances"] = {"angle_rad": args.tol_angle, "reaction_rel": args.tol_reaction}
        d["passed"] = passed
        if args.plot:
            d["plot"] = args.plot
        print(dumps_json(d))
        return 0 if passed else 1
    u = c.coordinate_unit
    print(f"model      {c.model}   operation {c.operation}   (toggledyn {c.toggledyn_version} "
          f"vs Exudyn {c.engine_version})")
    print(f"motion     0 -> {c.t_end * 1e3:.4f} ms (ends at: {c.end_reason}); friction "
          f"{c.friction}" + (f" (Exudyn: {c.exudyn_friction})" if c.friction != "off" else ""))
    ts = c.toggledyn_settings
    print(f"settings   toggledyn {ts['engine']} engine ({ts['integrator']}) rtol "
          f"{ts['rtol']:.0e}; "
          f"Exudyn {c.exudyn_settings['solver']} (TrapezoidalIndex2 = Newmark "
          f"beta 1/4, gamma 1/2, index-2 constraints), step {c.step_used:.4g} s, "
          f"{c.n_steps} steps" + (", Richardson reference" if c.richardson else ""))
    print(f"angles     max |diff| {c.max_angle_diff_rad:.3e} rad (theta {c.max_theta_diff:.3e} "
          f"{u})" + _fmt_tol(c.max_angle_diff_rad, args.tol_angle))
    print(f"CG         max |diff| {c.max_cg_diff_m:.3e} m")
    print(f"reactions  max |diff| {c.max_reaction_diff_N:.3e} N = {c.max_reaction_diff_rel:.3e} "
          f"of the reaction's peak (largest peak {c.reaction_peak_N:.4g} N)"
          + _fmt_tol(c.max_reaction_diff_rel, args.tol_reaction))
    for ch in c.channels:
        if ch.kind in ("reaction", "moment"):
            print(f"  {ch.name:<28} {ch.max_abs:10.3e} {ch.unit:<4} peak {ch.peak:10.4g}   "
                  f"rel {ch.rel:.3e}")
    print(f"energy     change of T+V differs by {c.energy_diff_rel:.3e} of the peak kinetic "
          f"energy; kinetic {c.kinetic_diff_rel:.3e}; own drift toggledyn "
          f"{c.toggledyn_energy_drift_rel:.2e}, Exudyn {c.exudyn_energy_drift_rel:.2e}")
    if c.exudyn_error_angle_rad is not None:
        print(f"richardson Exudyn's own error estimate: angle {c.exudyn_error_angle_rad:.3e} rad, "
              f"reaction {c.exudyn_error_reaction_rel:.3e} of peak")
    print(f"timing     toggledyn {c.toggledyn_time_s:.3f} s, Exudyn {c.exudyn_time_s:.3f} s "
          f"(solver only)")
    for n in c.notes:
        print(f"note       {n}")
    if args.plot:
        print(f"plot       {args.plot}")
    if not passed:
        print("result     FAILED: a stated tolerance is exceeded")
    return 0 if passed else 1
