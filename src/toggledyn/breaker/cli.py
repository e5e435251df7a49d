"""``toggledyn close|open|sequence``: breaker operations with results and energy books."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from toggledyn import cli_options as opt
from toggledyn.breaker.results import BreakerResults
from toggledyn.errors import OptionError
from toggledyn.text import dumps_json, escape_mathtext, safe_filename

#: ``--margin-tol``: the bracket width of the preload factor
MARGIN_TOL = opt.number(1e-4, 0.5, what="a bracket width")
#: ``--rtol`` of a breaker operation when only ``--atol`` is given, and --atol / --rtol
RTOL_DEFAULT, ATOL_RATIO = 1e-9, 1e-3


def add_breaker_arguments(p: argparse.ArgumentParser, sequence: bool = False) -> None:
    from toggledyn.cli import ALIGN_TIME, add_t_end, add_tolerances

    p.add_argument("model", help="model file (TOML) or bundled example name")
    if sequence:
        p.add_argument("sequence", help="operations O, C and CO joined by '-', with dead "
                                        "times (s, ms, min) between them, e.g. O-C-O or "
                                        "O-0.3s-CO-3min-CO; CO@10ms or CO@5mm is a "
                                        "trip-free CO (tripped 10 ms after release, or "
                                        "at 5 mm of travel)")
    p.add_argument("--friction", choices=("coupled", "off") if sequence else
                   ("coupled", "lagged", "off"), default="coupled",
                   help="joint friction: consistent with the reactions at every evaluation "
                   "(coupled, default)" + ("" if sequence else ", the paper's one-step lag "
                                           "(lagged, needs --method rk4)") + ", or none")
    add_tolerances(p, f"relative tolerance (default {RTOL_DEFAULT:g})", ATOL_RATIO)
    p.add_argument("--engine", choices=("auto", "tabulated", "coupled"), default="auto",
                   help="auto (default): the compiled tabulated engine where it models the "
                        "operation, else the coupled engine; the one that ran is printed")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    if sequence:  # a sequence takes no other option (its steps run to their stops)
        return
    add_t_end(p)
    p.add_argument("--method", choices=("adaptive", "rk4"), default="adaptive",
                   help="integrator: adaptive Dormand–Prince with events (default) or the "
                   "paper's fixed-step classical RK4 (on the compiled engine)")
    p.add_argument("--dt", type=opt.quantity("time", 0.0, 1.0, lo_open=True), default=None,
                   help="RK4 step, s or with a unit ('10 us'; default: run time / 2000; at "
                   f"most {opt.MAX_RK4_STEPS:,} steps)")
    p.add_argument("--no-margin", dest="margin", action="store_false",
                   help="skip the dynamic margin (closing: bisecting the closing-spring "
                        "preload takes about eight more simulations)")
    p.add_argument("--margin-tol", type=MARGIN_TOL, default=0.01,
                   help="bracket width of the preload factor (default 0.01; 1e-4 … 0.5)")
    p.add_argument("--plot", metavar="DIR", help="write travel, speed, energy and Sankey plots")
    p.add_argument("--csv", metavar="FILE.csv", help="write every channel over time")
    p.add_argument("--measured", metavar="CURVE.csv",
                   help="compare the first pole's travel with a measured curve (time, travel;"
                        " units in the header, travel from the open position)")
    p.add_argument("--align", choices=("release", "touch", "separation"), default="release",
                   help="align the measured curve at release (t = 0) or at an event")
    p.add_argument("--align-time", type=ALIGN_TIME, default=None,
                   help="time of that event in the measured curve, ms or with a unit")
    p.add_argument("--measured-plot", metavar="FILE.png", help="overlay plot")
    p.add_argument("--trip-at", metavar="WHEN", default=None,
                   help="close: trip-free operation, the trip latch released at a time "
                        "after release (e.g. 10ms) or a pole travel from open (e.g. 5mm); "
                        "runs on the coupled engine (two degrees of freedom)")
    p.add_argument("--trip-window", metavar="N", type=int, default=None,
                   help="close: the trip-free window, a trip at every 1/N of the closing "
                        "stroke (release to latched); a table, and with --plot DIR its plot")
    if not sequence:
        p.add_argument("--spec", metavar="SPEC.toml",
                       help="tolerance windows for the simulated analyser test report (a spec "
                            "file or a bundled spec's name, e.g. vacuum-breaker; default the "
                            "model's [breaker.tolerances], if any)")


def _fmt(v: float, scale: float = 1.0, nd: int = 3) -> str:
    return "—" if v is None or not math.isfinite(v) else f"{v * scale:.{nd}f}"


def format_results(b: BreakerResults) -> str:
    """The results and ledger as text tables like the paper's Tables 1 and 2."""
    lines = [f"operation {b.operation} ({b.kind})   status: {b.status}"]
    if b.kind == "closing":
        lines += [f"  closed: {'yes' if b.closed else 'NO'}   latched: "
                  f"{'yes' if b.latched else 'NO'}",
                  f"  closing time (release → touch)  {_fmt(b.closing_time_s, 1e3, 2)} ms"
                  f"   pole spread {_fmt(b.pole_spread_s, 1e3, 3)} ms",
                  f"  time to latched                 {_fmt(b.time_to_latched_s, 1e3, 2)} ms",
                  f"  contact speed at touch          {_fmt(b.contact_speed_at_touch_m_s)} m/s",
                  f"  average speed {_fmt(b.window_m[0], 1e3, 1)}–{_fmt(b.window_m[1], 1e3, 1)}"
                  f" mm        {_fmt(b.average_speed_m_s)} m/s",
                  f"  wipe at the end                 {_fmt(b.wipe_m, 1e3, 3)} mm",
                  f"  contact force at the end        {_fmt(b.contact_force_N, 1, 0)} N"
                  " (least pole)",
                  f"  overtravel                      {_fmt(b.overtravel_m, 1e3, 3)} mm",
                  f"  bounces                         {b.bounce_count}, lasting "
                  f"{_fmt(b.bounce_duration_s, 1e3, 3)} ms"]
    else:
        lines += [f"  opening time (release → separation) {_fmt(b.opening_time_s, 1e3, 2)} ms",
                  f"  speed at separation             {_fmt(b.speed_at_separation_m_s)} m/s",
                  f"  average speed {_fmt(b.window_m[0], 1e3, 1)}–{_fmt(b.window_m[1], 1e3, 1)}"
                  f" mm        {_fmt(b.opening_speed_m_s)} m/s",
                  f"  overtravel past open            {_fmt(b.overtravel_m, 1e3, 3)} mm"]
    if b.peak_reactions_N:
        j, v = max(b.peak_reactions_N.items(), key=lambda kv: kv[1])
        lines.append(f"  peak joint reaction             {v:.0f} N (joint {j})")
    if math.isfinite(b.latch_load_peak_N):
        lines.append(f"  peak latch load                 {b.latch_load_peak_N:.0f} N")
    L = b.ledger
    if L is not None:
        lines.append("  energy ledger (J)")
        for k, v in L.released.items():
            role = L.roles.get(k, "")
            lines.append(f"    released by {k:<16} {v:10.4f}  {role}")
        for k, v in L.friction.items():
            if v:
                lines.append(f"    friction at {k:<16} {v:10.4f}")
        for k, v in L.impacts.items():
            lines.append(f"    impacts on {k:<17} {v:10.4f}")
        for k, v in L.contacts.items():
            if v:
                lines.append(f"    dissipated in contact {k:<7} {v:10.4f}")
        if L.dampers:
            lines.append(f"    dampers                      {L.dampers:10.4f}")
        lines.append(f"    kinetic at the end           {sum(L.kinetic_end.values()):10.4f}")
        lines.append(f"    closure residual             {L.residual:10.3g}  "
                     f"(relative {L.residual_rel:.2e})")
        if L.by_role("closing") > 0:
            p = L.paper()
            lines += ["  the paper's books (Tables 1 and 2)",
                      f"    E1 released by closing spring   {p.E1:9.3f} J",
                      f"    E2 stored in opening springs    {p.E2:9.3f} J",
                      f"    E3 stored in contact springs    {p.E3:9.3f} J",
                      f"    E4 = E3 + E6                    {p.E4:9.3f} J",
                      f"    E5 friction                     {p.E5:9.3f} J",
                      f"    E6 impacts and contacts         {p.E6:9.3f} J",
                      f"    E7 energy margin (paper)        {p.E7:9.3f} J = {p.margin_pct:.2f} %",
                      f"    efficiency by eq. 5             {p.efficiency_eq5_pct:9.2f} %",
                      f"    Table 2's ratio (E2+E3)/E1      {p.efficiency_table2_pct:9.2f} %"]
    if b.dynamic_margin_bracket is not None:
        lo, hi = b.dynamic_margin_bracket
        lines.append(f"  dynamic margin                  {b.dynamic_margin_pct:.2f} % of the "
                     f"closing spring's energy (closes at preload ×{hi:.4f}, fails at ×{lo:.4f})")
    return "\n".join(lines)


def _plots(b: BreakerResults, r: Any, mech: Any, out: str) -> list[Path]:
    from toggledyn.report.breaker_plots import (
        plot_energy_stack,
        plot_sankey,
        plot_speed,
        plot_travel,
        save_figure,
    )

    d = Path(out)
    br = mech.breaker
    from toggledyn.breaker.results import _speed

    esc = escape_mathtext  # names are the user's: drawn literally, never as mathtext
    stem = safe_filename(b.operation, "operation")  # and never a path outside DIR
    title = esc(f"{mech.name}: {b.operation}")
    travel = {esc(p.name): r[f"travel.{p.name}"] for p in br.poles}  # added by _run_one
    speed = {esc(p.name): _speed(r, p.travel) for p in br.poles}
    from toggledyn.report.plots import merge_events

    evs = merge_events([(e.t, e.kind, esc(e.name)) for e in r.events
                        if e.kind in ("touch", "separation", "latched", "rest", "impact") and (
                            e.kind != "touch" or e.name in {p.touch for p in br.poles})],
                       float(r.t[-1] - r.t[0]))
    files = [save_figure(plot_travel(r.t, travel, evs, title=title), d / f"{stem}-travel.png"),
             save_figure(plot_speed(r.t, speed, evs, title=title), d / f"{stem}-speed.png")]
    # every term of the books (energy held in compliant contacts included): the stack
    # sums to the released energy to the books' residual
    from toggledyn.report.breaker_plots import energy_stack_terms

    closing = b.ledger is not None and b.ledger.by_role("closing") > 0
    terms, rel = energy_stack_terms(r.channels, b.ledger.roles if b.ledger else {},
                                    [c.name for c in mech.contacts],
                                    "closing" if closing else None)
    label = "released by closing spring" if closing else "released by springs and loads"
    files.append(save_figure(plot_energy_stack(r.t, terms, rel, title=esc(b.operation),
                                               signed=True, released_label=label),
                             d / f"{stem}-energy.png"))
    if b.ledger is not None and b.ledger.by_role("closing") > 0:
        p = b.ledger.paper()
        L = b.ledger
        flows = {"E2 opening springs": p.E2, "E3 contact springs": p.E3,
                 "E5 friction": p.E5, "E6 impacts": sum(L.impacts.values()),
                 "E6 contacts": sum(L.contacts.values()), "dampers": L.dampers,
                 "kinetic at end": sum(L.kinetic_end.values())}
        other = {k: -v for k, v in L.released.items() if L.roles.get(k) not in (
            "closing", "opening", "contact") and abs(v) > 1e-12}
        flows.update({esc(f"stored in {k}"): v for k, v in other.items()})
        files.append(save_figure(plot_sankey("E1 closing spring", p.E1, flows,
                                             title=esc(f"{mech.name}: energy distribution")),
                                 d / f"{stem}-sankey.png"))
    return files


def _settings(args: argparse.Namespace, op: Any = None) -> Any:
    """The integrator settings of the options; with ``op``, its ``[[operations]]``
    table's settings where no option is given."""
    from toggledyn.cli import tolerances
    from toggledyn.dynamics.coupled import CoupledSettings

    if getattr(args, "method", "adaptive") == "rk4":  # the compiled engine's fixed step
        from toggledyn.dynamics.integrate import RK4, rk4_settings

        t_end = args.t_end if args.t_end is not None else op.t_end
        dt = args.dt if args.dt is not None else t_end / 2000
        opt.check_rk4_step(dt, t_end)
        return rk4_settings(RK4(dt=dt), t_end)
    given = tolerances(args, RTOL_DEFAULT, ATOL_RATIO)
    return CoupledSettings.of_operation(op, **given) if op is not None else \
        CoupledSettings(**given)


def _check_options(args: argparse.Namespace) -> None:
    """Everything about the options that can be checked before a simulation."""
    from toggledyn.cli import check_outputs

    method = getattr(args, "method", "adaptive")
    if method == "adaptive" and getattr(args, "dt", None) is not None:
        raise OptionError("--dt is the step of --method rk4; the adaptive integrator "
                          "chooses its own steps (set its accuracy with --rtol / --atol)")
    if method == "rk4" and any(getattr(args, k, None) is not None
                               for k in ("rtol", "atol", "max_step", "t_out")):
        raise OptionError("--rtol / --atol / --max-step / --t-out set the adaptive "
                          "integrator; --method rk4 takes a fixed step, --dt")
    if args.friction == "lagged" and method != "rk4":
        raise OptionError("--friction lagged (the paper's one-step lag) needs the fixed-step "
                          "integrator: add --method rk4, or use --friction coupled")
    if method == "rk4" and getattr(args, "engine", "auto") == "coupled":
        raise OptionError("--method rk4 runs on the compiled engine; the coupled engine is "
                          "adaptive: use --engine auto or tabulated")
    if method == "rk4" and (getattr(args, "trip_at", None) is not None
                            or getattr(args, "trip_window", None) is not None):
        raise OptionError("a trip-free run has two degrees of freedom and runs on the "
                          "coupled engine, which is adaptive: leave out --method rk4")
    if getattr(args, "measured", None) is None:
        for name, val in (("--align-time", getattr(args, "align_time", None)),
                          ("--measured-plot", getattr(args, "measured_plot", None))):
            if val is not None:
                raise OptionError(f"{name} applies to a comparison: add --measured CURVE.csv")
    if getattr(args, "align_time", None) is not None and args.align == "release":
        raise OptionError("--align-time is the time of the --align event in the measured "
                          "curve; with --align release both curves start at t = 0: give "
                          "--align touch or separation, or leave --align-time out")
    if getattr(args, "measured", None) is not None:
        args.measured = opt.resolve_curve(args.measured)
        opt.check_input_file(args.measured, "--measured")
    check_outputs(args, plot_is_dir=True)


def _run_trip_window(args: argparse.Namespace) -> int:
    """``toggledyn close MODEL --trip-window N``: a trip at every 1/N of the stroke."""
    from toggledyn.breaker.tripfree import format_window, trip_free_window
    from toggledyn.cli import load_model_arg

    if args.trip_at is not None:
        raise OptionError("give --trip-at (one trip) or --trip-window (the window), not both")
    if not 1 <= args.trip_window <= 50:
        raise OptionError(f"--trip-window takes 1 … 50 trips, got {args.trip_window}")
    if getattr(args, "engine", "auto") == "tabulated":
        raise OptionError("the trip-free window needs the coupled engine: use --engine "
                          "coupled or auto")
    _check_options(args)
    mech = load_model_arg(args.model)
    op = mech.operation(breaker_of_model(mech))
    n = args.trip_window
    pts = trip_free_window(mech, [(i + 1) / n for i in range(n)], friction=args.friction,
                           settings=_settings(args, op), t_end=args.t_end)
    files = []
    if args.plot:
        from toggledyn.report.breaker_plots import plot_trip_free_window
        from toggledyn.report.plots import save

        out = Path(args.plot)
        out.mkdir(parents=True, exist_ok=True)
        f = out / f"{mech.name}-trip-free-window.png"
        save(plot_trip_free_window([p.result.trip_time_s * 1e3 for p in pts],
                                   [p.result.max_travel_m * 1e3 for p in pts],
                                   [p.result.parting_time_s * 1e3 for p in pts],
                                   [p.result.parted for p in pts],
                                   stroke_pct=[p.fraction * 100 for p in pts],
                                   title=f"{mech.name}: trip-free window"), str(f))
        files.append(f)
    if args.json:
        print(dumps_json({"model": mech.name, "trip_free_window": [
            {"fraction": p.fraction, **p.result.as_dict()} for p in pts],
            "plots": [str(f) for f in files]}))
        return 0
    print(f"model {mech.name}   friction: {args.friction}   engine: coupled (exact "
          "provider; trip-free needs it)")
    print(format_window(pts))
    for f in files:
        print(f"wrote {f}")
    return 0


def breaker_of_model(mech: Any) -> str:
    """The name of the closing operation of ``mech``'s [breaker] table."""
    from toggledyn.breaker.results import breaker_of

    br = breaker_of(mech)
    if br.closing is None:
        from toggledyn.errors import ModelError

        raise ModelError("the [breaker] table names no closing operation", mech.name)
    return br.closing


def _run_trip_free(args: argparse.Namespace) -> int:
    """``toggledyn close MODEL --trip-at WHEN``: the trip-free run and its numbers."""
    from toggledyn.breaker.results import breaker_of, open_positions
    from toggledyn.breaker.tripfree import format_trip_free, trip_free_results
    from toggledyn.cli import load_model_arg
    from toggledyn.dynamics.tripfree import Trip, simulate_trip_free

    for name, given in (("--measured", args.measured), ("--spec", args.spec)):
        if given is not None:
            raise OptionError(f"{name} does not apply to a trip-free run (--trip-at)")
    if getattr(args, "engine", "auto") == "tabulated":
        raise OptionError("a trip-free run (--trip-at) needs the coupled engine (the main "
                          "linkage moves with two degrees of freedom): use --engine coupled "
                          "or auto")
    _check_options(args)
    trip = Trip.parse(args.trip_at)
    mech = load_model_arg(args.model)
    br = breaker_of(mech)
    if br.closing is None:
        from toggledyn.errors import ModelError

        raise ModelError("the [breaker] table names no closing operation", mech.name)
    op = mech.operation(br.closing)
    xo = open_positions(mech)
    r = simulate_trip_free(mech, trip, settings=_settings(args, op), friction=args.friction,
                           t_end=args.t_end, x_open=xo)
    tfr = trip_free_results(r, mech, x_open=xo)
    for p in br.poles:  # travel from the open position, m
        r.channels[f"travel.{p.name}"] = r[p.travel] - xo[p.name]
    if args.csv:
        r.to_csv(args.csv, mech)
    if args.json:
        print(dumps_json({"model": mech.name, "trip_free": tfr.as_dict(),
                          "settings": r.settings}))
        return 0
    print(f"model {mech.name}   friction: {args.friction}   engine: "
          f"{r.settings.get('engine', '?')} (exact provider; trip-free needs it)")
    print(format_trip_free(tfr))
    return 0


def _run_one(args: argparse.Namespace, which: str) -> int:
    from toggledyn.breaker.analyser import analyse, format_report, tolerances_of
    from toggledyn.breaker.results import breaker_of, breaker_results
    from toggledyn.cli import load_model_arg
    from toggledyn.dynamics.engine import simulate_operation

    _check_options(args)
    mech = load_model_arg(args.model)
    br = breaker_of(mech)
    tol = tolerances_of(mech, args.spec)  # read before simulating: a bad spec fails fast
    if args.spec is not None and tol is not None and tol.for_kind(which) is None:
        from toggledyn.errors import ModelError

        raise ModelError(f"the spec has no [{which}] windows: add them, or use it with "
                         f"toggledyn {'open' if which == 'closing' else 'close'}", args.spec)
    opname = br.closing if which == "closing" else br.opening
    if opname is None:
        from toggledyn.errors import ModelError

        raise ModelError(f"the [breaker] table names no {which} operation", mech.name)
    op = mech.operation(opname)
    settings = _settings(args, op)
    r = simulate_operation(mech, op, settings=settings,
                           friction=args.friction, t_end=args.t_end,
                           engine=getattr(args, "engine", "auto"))
    from toggledyn.breaker.results import open_positions

    xo = open_positions(mech)
    b = breaker_results(r, mech, x_open=xo, kind=which)
    dm = None
    if args.margin and which == "closing":
        from dataclasses import replace

        from toggledyn.design.margin import dynamic_margin

        # the nominal run is the bracket's upper end when it used the default settings
        from toggledyn.dynamics.coupled import CoupledSettings

        same = settings == CoupledSettings() and args.t_end is None
        dm = dynamic_margin(mech, friction=args.friction, tol=args.margin_tol, nominal=b,
                            nominal_result=r if same else None, x_open=xo,
                            engine=args.engine, rtol=settings.rtol,
                            method=getattr(args, "method", "adaptive"), dt=settings.dt)
        b = replace(b, dynamic_margin_pct=dm.margin_pct,
                    dynamic_margin_bracket=(dm.bracket.lo_fails, dm.bracket.hi_ok))
    rep = None
    if tol is not None and (args.spec is not None or tol.for_kind(which) is not None):
        rep = analyse(tol, b, r, br, xo)
    for p in br.poles:  # travel from the open position, m
        r.channels[f"travel.{p.name}"] = r[p.travel] - xo[p.name]
    cmp = None
    if args.measured:
        from toggledyn.measured import compare_curve, load_curve

        curve = load_curve(args.measured, quantity="length")
        align = args.align
        if align != "release":
            touch = br.poles[0].touch
            align = next((e.name for e in r.events if e.kind == align and e.name == touch),
                         align)
        cmp = compare_curve(r, curve, f"travel.{br.poles[0].name}", align=align,
                            event_time_measured=args.align_time)  # s (the option's type)
        if args.measured_plot:
            from toggledyn.report.plots import plot_curve_comparison, save

            save(plot_curve_comparison(cmp), args.measured_plot)
    if args.csv:
        r.to_csv(args.csv, mech)
    files = _plots(b, r, mech, args.plot) if args.plot else []
    if args.json:
        d = b.as_dict()
        d.update({"model": mech.name, "dynamic_margin_pct": d.get("dynamic_margin_pct"),
                  "plots": [str(f) for f in files], "settings": r.settings})
        if dm is not None:
            d["dynamic_margin"] = dm.as_dict()
        if cmp is not None:
            d["measured"] = cmp.as_dict()
        if rep is not None:
            d["analyser"] = rep.as_dict()
        print(dumps_json(d))
        return 0
    print(f"model {mech.name}   friction: {args.friction}   engine: "
          f"{r.settings.get('engine', '?')}")
    print(format_results(b))
    if rep is not None:
        print("\n".join(format_report(rep)))
    if cmp is not None:
        print(f"  measured travel vs {args.measured}: RMS {cmp.rms * 1e3:.4g} mm, largest "
              f"{cmp.max_abs * 1e3:.4g} mm (aligned at {args.align})")
    for f in files:
        print(f"wrote {f}")
    return 0


def cmd_close(args: argparse.Namespace) -> int:
    """Close a breaker model: closing time, touch speed, wipe, bounce, ledger, margins;
    with ``--trip-at``, a trip-free run."""
    if getattr(args, "trip_window", None) is not None:
        return _run_trip_window(args)
    if getattr(args, "trip_at", None) is not None:
        return _run_trip_free(args)
    return _run_one(args, "closing")


def cmd_open(args: argparse.Namespace) -> int:
    """Open a breaker model: opening time, speed at separation, ledger."""
    if getattr(args, "trip_at", None) is not None or getattr(args, "trip_window", None):
        raise OptionError("--trip-at and --trip-window apply to toggledyn close (a trip "
                          "during the closing)")
    return _run_one(args, "opening")


def _shown(v: float) -> float:
    """``v`` for a 3-decimal column: rounding-level values (|v| < 5e-4) shown as 0."""
    return 0.0 if abs(v) < 5e-4 else v


def format_summary(sq: Any) -> str:
    """The sequence's summary table (one row per operation, the energy columns summed)
    and its books, as text."""
    head = (f"{'step':<12}{'op':<4}{'start s':>11}{'time ms':>9}{'speed m/s':>10}"
            f"{'closed':>7}{'latched':>8}{'parted':>7}{'released J':>11}{'stored J':>10}"
            f"{'dissip. J':>10}{'recharge J':>11}")
    lines = [f"summary of {sq.sequence}", head, "-" * len(head)]
    for r in sq.rows():
        tag = f"{r['step']} {r['part']}" if r["part"] != r["operation"] else str(r["step"])
        yes = {True: "yes", False: "no"}
        lines.append(
            f"{tag:<12}{r['operation']:<4}{r['start_s']:>11.4f}{_fmt(r['time_s'], 1e3, 2):>9}"
            f"{_fmt(r['speed_m_s']):>10}{yes[r['closed']]:>7}"
            f"{yes[r['latched']] if r['kind'] == 'closing' else '':>8}"
            f"{yes[r['parted']] if r.get('parted') is not None else '':>7}"
            f"{_fmt(r['released_J'], 1, 3):>11}{_fmt(r['stored_J'], 1, 3):>10}"
            f"{_fmt(r['dissipated_J'], 1, 3):>10}{_fmt(_shown(r['recharge_J']), 1, 3):>11}")
    t = sq.totals()
    lines += ["-" * len(head),
              f"{'total':<58}{t['released_J']:>11.3f}{t['stored_J']:>10.3f}"
              f"{t['dissipated_J']:>10.3f}{t['recharge_J']:>11.3f}"]
    bk = sq.books()
    kin = bk["kinetic_change_J"] + bk["kinetic_between_J"]
    lines.append(f"books of the sequence: recharge work {bk['recharge_work_J']:.4f} J − rise of "
                 f"stored energy {bk['held_change_J']:.4f} J = dissipated "
                 f"{bk['dissipated_J']:.4f} J + kinetic {kin:.3g} J; residual "
                 f"{bk['residual_J']:.3g} J "
                 f"(relative {bk['residual_rel']:.2e})")
    rt = sq.recharge_time_s
    lines.append("closing-spring recharge: " + (
        f"{rt:g} s ([breaker] recharge_time), complete before every closing" if rt is not None
        else "no [breaker] recharge_time declared: dead times not checked against it"))
    return "\n".join(lines)


def cmd_sequence(args: argparse.Namespace) -> int:
    """Run an operating sequence such as O-C-O or O-0.3s-CO-3min-CO."""
    from toggledyn.breaker.sequence import parse_sequence, run_sequence
    from toggledyn.cli import load_model_arg

    _check_options(args)
    parse_sequence(args.sequence)  # a bad sequence fails before the model is read
    mech = load_model_arg(args.model)
    sq = run_sequence(mech, args.sequence, friction=args.friction, settings=_settings(args),
                      engine=args.engine)
    if args.json:
        print(dumps_json({"model": mech.name, **sq.as_dict()}))
        return 0
    print(f"model {mech.name}   sequence {args.sequence}   friction: {args.friction}")
    for s in sq.steps:
        part = f" ({s.letter} of {s.part})" if s.part != s.letter else ""
        dead = f", {s.dead_time_s:g} s after the previous operation" if s.dead_time_s else ""
        print(f"--- step {s.step}{part}: {s.operation} at t = {s.start_s:.4f} s on the sequence "
              f"clock{dead}   engine: {s.result.settings.get('engine', '?')}")
        if s.part == "CO" and s.letter == "O":
            print(f"  open command as the close latched; the close's kinetic energy then "
                  f"{s.kinetic_at_command_J:.2g} J (not carried over)")
        if s.returned:
            print(f"  return before this operation (recharge, latch reset): "
                  f"{s.return_work_J:.4f} J of work done on the springs")
        if s.trip_free is not None:  # a trip-free CO: the close tripped while closing
            from toggledyn.breaker.tripfree import format_trip_free

            print(format_trip_free(s.trip_free))
        else:
            print(format_results(s.breaker))
    print(format_summary(sq))
    return 0
