"""The ``toggledyn`` command line: a thin table of subcommands over the public API.

Every MODEL argument accepts a path to a TOML model file or a bundled example's name.
Errors in the input — a bad option, a bad file, an output that cannot be written, a
missing optional dependency — print one clear line to stderr and exit with status 2,
before any simulation starts.  ``--json`` output is strict JSON (non-finite numbers are
``null``); names from the user's files are printed with control characters escaped.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import re
import signal
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, NoReturn, TextIO

from toggledyn import cli_options as opt
from toggledyn.errors import OptionError, ToggledynError
from toggledyn.text import dumps_json, for_terminal, shorten


def load_model_arg(model: str, operation: str | None = None) -> Any:
    """The model of a MODEL argument (after checking ``--operation`` is not blank)."""
    import toggledyn as td

    check_operation(operation)
    try:
        is_path = Path(model).exists()
    except OSError:  # a name too long for the file system: not a file
        is_path = False
    if is_path:
        opt.check_input_file(model, "MODEL")
    return td.load_model(model)


def check_operation(operation: str | None) -> None:
    """Refuse a blank ``--operation`` (it would silently pick the first operation)."""
    if operation is not None and not operation.strip():
        raise OptionError("--operation: expected an operation name, got an empty string "
                          "(leave the option out for the model's first operation)")


def tolerances(args: argparse.Namespace, rtol_default: float, atol_ratio: float,
               declared: bool = False) -> dict[str, Any]:
    """The adaptive integrator's settings of ``--rtol`` / ``--atol`` / ``--max-step`` /
    ``--t-out``: each as given, an absent ``--atol`` as ``--rtol`` × ``atol_ratio``,
    none given: empty (the engine's or the operation table's defaults).

    ``--max-step`` and ``--t-out`` set the coupled engine's integrator; a command that
    may run on the tabulated engine (an ``--engine`` option other than ``coupled``)
    refuses them rather than ignore them, and a sequence refuses ``--t-out`` (its
    steps each start their own clock).  ``declared``: the command's engine rule
    (:func:`toggledyn.dynamics.engine.refusal`) takes them itself (``run``: they send
    the run to the exact engine)."""
    out: dict[str, Any] = {}
    max_step, t_out = getattr(args, "max_step", None), getattr(args, "t_out", None)
    for name, val in (("--max-step", max_step), ("--t-out", t_out)):
        if val is None:
            continue
        if not declared and getattr(args, "engine", "coupled") != "coupled":
            raise OptionError(f"{name} sets the coupled engine's adaptive integrator; the "
                              "compiled tabulated engine chooses its own steps and samples: "
                              "add --engine coupled")
        if name == "--t-out" and getattr(args, "sequence", None) is not None:
            raise OptionError("--t-out sets the output times of one operation; a sequence "
                              "runs several (use toggledyn close or open with --t-out)")
    if max_step is not None:
        out["max_step"] = max_step
    if t_out is not None:
        out["t_out"] = t_out
    if args.rtol is None and args.atol is None:
        return out
    rtol = rtol_default if args.rtol is None else args.rtol
    atol = rtol * atol_ratio if args.atol is None else args.atol
    return {"rtol": rtol, "atol": atol, **out}


def _check_run_options(args: argparse.Namespace) -> None:
    """The checks of ``run`` that need no model: option combinations, files, extras."""
    if args.method == "adaptive" and args.dt is not None:
        raise OptionError("--dt is the step of --method rk4; the adaptive integrator "
                          "chooses its own steps (set its accuracy with --rtol / --atol)")
    if args.method == "rk4" and (args.rtol is not None or args.atol is not None
                                 or args.max_step is not None or args.t_out is not None):
        raise OptionError("--rtol / --atol / --max-step / --t-out set the adaptive "
                          "integrator; --method rk4 takes a fixed step, --dt")
    if args.friction == "lagged" and args.method != "rk4":
        raise OptionError("--friction lagged (the paper's one-step lag) needs the "
                          "fixed-step integrator: add --method rk4, or use --friction "
                          "coupled")
    if args.measured is None:
        for name, val in (("--measured-channel", args.measured_channel),
                          ("--align-time", args.align_time),
                          ("--measured-plot", args.measured_plot)):
            if val is not None:
                raise OptionError(f"{name} applies to a comparison: add --measured CURVE.csv")
    if args.align_time is not None and args.align == "release":
        raise OptionError("--align-time is the time of the --align event in the measured "
                          "curve; with --align release both curves start at t = 0: name "
                          "the event with --align, or leave --align-time out")
    args.measured = opt.resolve_curve(args.measured)
    opt.check_input_file(args.measured, "--measured")
    check_outputs(args)


def check_outputs(args: argparse.Namespace, plot_is_dir: bool = False) -> None:
    """Refuse unwritable ``--csv`` / ``--plot`` / ``--measured-plot`` paths and a plot
    without matplotlib, before any work."""
    opt.check_output_file(getattr(args, "csv", None), "--csv")
    plot = getattr(args, "plot", None)
    if plot_is_dir:
        opt.check_output_dir(plot, "--plot")
    else:
        opt.check_output_file(plot, "--plot", opt.PLOT_FORMATS)
    mplot = getattr(args, "measured_plot", None)
    opt.check_output_file(mplot, "--measured-plot", opt.PLOT_FORMATS)
    for name, val in (("--plot", plot), ("--measured-plot", mplot)):
        if val is not None:
            opt.require_extra("plot", name)


def _fmt_theta(value: float, unit: str) -> str:
    return f"{math.degrees(value):.4f} deg" if unit == "rad" else f"{value * 1e3:.4f} mm"


def cmd_examples(args: argparse.Namespace) -> int:
    """List the bundled example models."""
    from toggledyn.examples import example_description, example_names, example_path

    rows = [(n, example_description(n)) for n in example_names()]
    if args.json:
        print(dumps_json([{"name": n, "description": d, "path": str(example_path(n))}
                          for n, d in rows]))
        return 0
    width = max(len(n) for n, _ in rows)
    for n, d in rows:
        print(f"{n:<{width}}  {d}")
    return 0


def cmd_compile(args: argparse.Namespace) -> int:
    """Build the simulation kernel's machine code now (numba's cache; once per install)."""
    from toggledyn.dynamics import _kernel
    from toggledyn.precompile import precompile

    if not _kernel.needs_compile():
        print("the kernel's machine code for this processor is in numba's cache already")
        return 0
    wall = precompile()
    print(f"compiled the kernel into numba's cache in {wall:.0f} s")
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    """Simulate one operation and print a summary.

    The engine (``--engine``): ``auto`` runs the compiled tabulated engine whenever
    :func:`toggledyn.dynamics.engine.refusal` has no objection (as ``close`` does),
    else the exact engine — the single-assembly engine (``td.simulate``: coordinate
    switching at limit positions, change points) for one assembly, the coupled engine
    for several assemblies or contacts; ``exact`` always the exact engine, ``coupled``
    the coupled engine, ``tabulated`` refuses what the tables do not take.  The
    fixed-step RK4 method (``--method rk4``, with the paper's ``--friction lagged``)
    is the compiled engine's for every operation and the single-assembly engine's
    for one assembly (``--engine exact``).  A tabulated run that leaves its tables'
    range re-runs on the exact engine and says so (``settings["fallback"]``)."""
    import toggledyn as td

    _check_run_options(args)
    mech = load_model_arg(args.model, args.operation)
    from toggledyn.dynamics.coupled import CoupledSettings, needs_coupled
    from toggledyn.dynamics.engine import simulate_operation

    op = mech.operation(args.operation)
    coupled = needs_coupled(mech, op)
    engine = args.engine
    for what, given in (("--method rk4", args.method == "rk4"),
                        ("--friction lagged", args.friction == "lagged")):
        if given and engine == "coupled":
            raise OptionError(f"{what} is a scheme of the compiled engine (and of the "
                              "single-assembly engine); the coupled engine is adaptive "
                              "with coupled friction: use --engine auto"
                              + ("" if coupled else " or exact"))
        if given and engine == "exact" and coupled:
            raise OptionError(f"{what}: operation {shorten(op.name)!r} has contacts or "
                              "several assemblies, whose exact engine (the coupled one) is "
                              "adaptive with coupled friction; use --engine auto (the "
                              "compiled engine steps RK4)")
    t_end = op.t_end if args.t_end is None else args.t_end
    dt = None
    if args.method == "rk4":
        dt = args.dt if args.dt is not None else t_end / 2000
        opt.check_rk4_step(dt, t_end)
    t_end_run = args.t_end
    exact = None
    if coupled:  # several assemblies or contacts: no single path
        dyn = None
        given = tolerances(args, op.rtol or CoupledSettings.rtol, 1e-2, declared=True)
        if t_end_run is None and "t_out" in given:
            t_end_run = given["t_out"][-1]
        if dt is not None:  # the compiled engine's RK4, one sample per step
            from toggledyn.dynamics.integrate import RK4, rk4_settings

            settings = rk4_settings(RK4(dt=dt), t_end)
        else:
            settings = CoupledSettings.of_operation(op, **given)
    else:
        dyn = td.Dynamics(mech, args.operation)
        given = tolerances(args, op.rtol or td.Adaptive.rtol, 1e-2, declared=True)
        # the operation table's settings, then the options (td.simulate merges them)
        from toggledyn.dynamics.integrate import _integrator_for

        integ = _integrator_for(op, None, **{k: given.get(k)
                                             for k in ("rtol", "atol", "max_step", "t_out")})
        if t_end_run is None and integ.t_out is not None:
            t_end_run = integ.t_out[-1]
        if dt is not None:  # the compiled engine's RK4, one sample per step
            from toggledyn.dynamics.integrate import RK4, rk4_settings

            settings = rk4_settings(RK4(dt=dt), t_end)
        else:
            settings = CoupledSettings(method=integ.method, rtol=integ.rtol,
                                       atol=integ.atol, max_step=integ.max_step,
                                       n_out=integ.n_out, t_out=integ.t_out)

        def exact() -> td.SimulationResult:
            return td.simulate(mech, op, integrator=td.RK4(dt=dt) if args.method == "rk4"
                               else None, t_end=args.t_end, dynamics=dyn,
                               friction=args.friction, **given)
    res = simulate_operation(mech, op, settings=settings, friction=args.friction,
                             t_end=t_end_run, engine=engine, exact=exact)
    lo, hi = float(min(res.theta)), float(max(res.theta))
    from toggledyn.kinematics.channels import dead_centres

    dcs = dead_centres(dyn.path, lo, hi) if dyn is not None else []
    summary = res.summary()
    summary["dead_centres"] = [{"output": d.output, "theta": d.theta, "value": d.value,
                                "kind": d.kind} for d in dcs]
    # limit positions of the coordinate: a lock-up only where the run ended in one (the
    # single-assembly engine continues through them in another joint's coordinate)
    if dyn is not None:  # the limit positions at the ends of the range the motion covered
        dyn.path.scan(lo - 1.5 * dyn.path.step, hi + 1.5 * dyn.path.step)
    limits = list(dyn.path.limits.values()) if dyn is not None else []
    locked = res.status == "lockup"
    summary["lockups"] = [{"theta": lk.theta, "direction": lk.direction, "reason": lk.reason}
                          for lk in limits if locked]
    summary["limit_positions"] = [{"theta": lk.theta, "direction": lk.direction}
                                  for lk in limits]
    summary["coordinate_switches"] = sum(1 for e in res.events if e.kind == "switch")
    summary["change_points"] = sum(1 for e in res.events if e.kind == "change_point")
    from toggledyn.energy import ledger

    book = ledger(res, mech)
    summary["ledger"] = book.as_dict()
    clamp = _clamp_forces(mech, res)
    if clamp:
        summary["clamp_force_N"] = {"at": "lock" if res.status == "rest" else "end",
                                    **clamp}
    if args.csv:
        res.to_csv(args.csv, mech)
    if args.plot:
        from toggledyn.report.plots import plot_motion, save

        save(plot_motion(res), args.plot)
    cmp = None
    if args.measured:
        from toggledyn.measured import compare_curve, load_curve

        channel = args.measured_channel or res.output or "theta"
        quantity = "angle" if channel.endswith("angle") or (
            channel == "theta" and res.coordinate_unit == "rad") else "length"
        curve = load_curve(args.measured, quantity=quantity)
        cmp = compare_curve(res, curve, channel, align=args.align,
                            event_time_measured=args.align_time)  # s (the option's type)
        summary["measured"] = cmp.as_dict()
        if args.measured_plot:
            from toggledyn.report.plots import plot_curve_comparison, save

            save(plot_curve_comparison(cmp), args.measured_plot)
    if args.json:
        print(dumps_json(summary))
        return 0
    u = res.coordinate_unit
    print(f"model      {res.model}")
    print(f"operation  {res.operation}  (coordinate: joint {op.coordinate})")
    print(f"integrator {describe_settings(res.settings)}  status: {res.status} — "
          f"{res.message}")
    print(f"engine     {describe_engine(res.settings)}")
    print(f"t_end      {res.t_end * 1e3:.4f} ms")
    print(f"theta      {_fmt_theta(res.theta[0], u)} -> {_fmt_theta(res.theta[-1], u)}")
    rate = "rad/s" if u == "rad" else "m/s"
    print(f"omega end  {res.omega[-1]:.6g} {rate}   max |omega| {max(abs(res.omega)):.6g} {rate}")
    print(f"kinetic    max {summary['kinetic_energy_max_J']:.6g} J, "
          f"end {summary['kinetic_energy_end_J']:.6g} J")
    print(f"energy     released {res.energy_released:.6g} J, friction "
          f"{summary['friction_loss_J']['total']:.6g} J, impacts {summary['impact_loss_J']:.6g} J"
          f", dampers {summary['damper_loss_J']:.6g} J")
    if summary["friction_loss_J"]["total"] > 0:
        per = ", ".join(f"{k} {v:.4g}" for k, v in summary["friction_loss_J"].items()
                        if k != "total")
        print(f"friction   per joint (J): {per}")
    conservative = (summary["friction_loss_J"]["total"] == 0 and summary["impacts"] == 0
                    and summary["damper_loss_J"] == 0)
    print(f"closure    residual of the energy books {res.closure_residual_rel:.3e} (relative)"
          + (f"; mechanical energy drift {res.energy_drift_rel:.3e}" if conservative else ""))
    print("ledger     energy released (+) / stored (−) by element, J:")
    for k, v in book.released.items():
        print(f"             {k:<24} {v:+.6g}")
    print(f"             kinetic energy at end    {sum(book.kinetic_end.values()):.6g} "
          f"(start {book.kinetic_start:.6g})")
    for k, v in book.impacts.items():
        print(f"             impacts on {k:<13} {v:.6g}")
    print(f"             residual                 {book.residual:.3g} "
          f"({book.residual_rel:.2e} relative)")
    if res.output and res.output in res.channels:
        y = res.channels[res.output]
        unit = "deg" if res.output.endswith("angle") else "mm"
        k = math.degrees(1) if unit == "deg" else 1e3
        print(f"output     {res.output}: {y[0] * k:.4f} -> {y[-1] * k:.4f} {unit}")
    for e in res.events:
        extra = f"  {e.detail}" if e.kind in ("impact", "stuck", "stalled") else ""
        print(f"event      {e.kind:<8} {e.name:<24} t = {e.t * 1e3:9.4f} ms  "
              f"theta = {_fmt_theta(e.theta, u)}{extra}")
    for b in (dyn.system.fixed if dyn is not None else ()):
        mag = res.channels[f"latch.{b.name}.magnitude"]
        k = int(max(range(len(mag)), key=lambda i: mag[i]))
        print(f"latch      {b.name} held with up to {mag[k]:.6g} N (at t = {res.t[k] * 1e3:.3f} ms)"
              f", moment {res.channels[f'latch.{b.name}.moment'][k]:.6g} N*m about its CG")
    if clamp:
        where = ("at lock (at rest on its stop)" if res.status == "rest"
                 else f"at the end ({res.status})")
        forces = ", ".join(f"{k} {abs(v):.6g} N" for k, v in clamp.items())
        print(f"clamp      force on the output body {where}: {forces}")
    for d in dcs:
        print(f"toggle     {d.output} reaches its {d.kind} at theta = {_fmt_theta(d.theta, u)}")
    for lk in limits:
        if locked:
            print(f"lock-up    at theta = {_fmt_theta(lk.theta, u)} ({lk.reason})")
        else:
            print(f"limit      the coordinate's range ends at theta = {_fmt_theta(lk.theta, u)}"
                  " (a limit position, not a lock-up: a motion that reaches it continues "
                  "in another joint's coordinate, event 'switch')")
    if cmp is not None:
        k, unit = (math.degrees(1), "deg") if cmp.channel.endswith("angle") or (
            cmp.channel == "theta" and u == "rad") else (1e3, "mm")
        print(f"measured   {cmp.channel} vs {args.measured}: RMS {cmp.rms * k:.4g} {unit}, "
              f"max {cmp.max_abs * k:.4g} {unit} at t = {cmp.t_at_max * 1e3:.3f} ms "
              f"({len(cmp.t)} samples, aligned at {args.align})")
    if args.plot:
        print(f"plot       {args.plot}")
    if args.csv:
        print(f"csv        {args.csv}")
    return 0


def _clamp_forces(mech: Any, res: Any) -> dict[str, float]:
    """Force (N, magnitude) at the end of the run of every spring and compliant contact
    acting on the body of the operation's output (the plunger of a clamp, the workpiece
    spring or contact it presses): the clamp force when the mechanism has locked."""
    from toggledyn.model.elements import Spring

    out = res.output or ""
    parts = out.split(".")
    body = parts[1] if parts[0] in ("point", "body") and len(parts) >= 3 else None
    if body is None:
        return {}
    forces: dict[str, float] = {}
    for f in mech.forces:
        if isinstance(f, Spring) and body in (f.a.split(".")[0], f.b.split(".")[0]):
            ch = res.channels.get(f"spring.{f.name}.force")
            if ch is not None:
                forces[f.name] = abs(float(ch[-1]))
    for c in mech.contacts:
        if body in (c.a.split(".")[0], c.b.split(".")[0]):
            ch = res.channels.get(f"contact.{c.name}.force")
            if ch is not None:
                forces[c.name] = abs(float(ch[-1]))
    return forces


def describe_settings(settings: dict[str, Any]) -> str:
    """The integrator and the tolerances (or step) actually used, in the CLI's terms."""
    parts = [str(settings.get("integrator", "?"))]
    if settings.get("method") and settings.get("engine") != "tabulated":  # the kernel: DP5
        parts[0] += f" {settings['method']}"
    extra = []
    if settings.get("dt") is not None:
        extra.append(f"dt {opt.fmt_quantity(float(settings['dt']), 'time')}")
    for k in ("rtol", "atol"):
        if settings.get(k) is not None:
            extra.append(f"{k} {float(settings[k]):.1e}")
    ms = settings.get("max_step")
    if ms is not None and math.isfinite(float(ms)):
        extra.append(f"max step {opt.fmt_quantity(float(ms), 'time')}")
    if settings.get("t_out") is not None:
        extra.append(f"{len(settings['t_out'])} output times")
    return parts[0] + (f" ({', '.join(extra)})" if extra else "")


def describe_engine(settings: dict[str, Any]) -> str:
    """The engine that ran, its provider and why it is not the compiled one (a refusal
    or a fallback), from a result's settings."""
    out = f"{settings.get('engine', '?')} (provider {settings.get('provider', '?')})"
    if settings.get("fallback"):
        out += f"; {settings['fallback']}"
    elif settings.get("tabulated_refused"):
        out += f"; not tabulated: {settings['tabulated_refused']}"
    return out


Command = tuple[Callable[[argparse.Namespace], int], Callable[[argparse.ArgumentParser], None]]


def _add_model(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", help="model file (.toml) or bundled example name")
    p.add_argument("--operation", "-o", default=None, help="operation name (default: first)")


def _add_run(p: argparse.ArgumentParser) -> None:
    _add_model(p)
    p.add_argument("--method", choices=("adaptive", "rk4"), default="adaptive",
                   help="integrator: adaptive with events (default: Dormand–Prince on the "
                   "compiled engine, DOP853 on the exact ones) or fixed-step classical RK4 "
                   "(the paper's; the compiled engine's for every operation, the "
                   "single-assembly engine's too)")
    p.add_argument("--dt", type=opt.quantity("time", 0.0, 1.0, lo_open=True), default=None,
                   help="RK4 step, s or with a unit ('10 us', 1e-5; default: run time / "
                   f"2000; at most {opt.MAX_RK4_STEPS:,} steps)")
    add_tolerances(p, "relative tolerance of the adaptive integrator")
    add_t_end(p)
    p.add_argument("--friction", choices=("coupled", "lagged", "off"), default="coupled",
                   help="joint friction: consistent with the reactions at every evaluation "
                   "(coupled, default), the paper's one-step lag (lagged, needs --method rk4), "
                   "or none")
    p.add_argument("--engine", choices=("auto", "tabulated", "coupled", "exact"),
                   default="auto",
                   help="auto (default): the compiled tabulated engine where it models the "
                   "run, else the exact engine (single-assembly or coupled); exact: always "
                   "the exact engine; the one that ran is in the summary's settings")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--plot", metavar="FILE.png", help="write θ(t) and output travel")
    p.add_argument("--csv", metavar="FILE.csv", help="write all time series (SI)")
    p.add_argument("--measured", metavar="CURVE.csv",
                   help="a measured curve (time, travel; units in the header such as "
                   "'t [ms]', 'travel [mm]') to compare with the operation's output")
    p.add_argument("--measured-channel", default=None,
                   help="channel to compare (default: the operation's output)")
    p.add_argument("--align", default="release",
                   help="align at 'release' (default) or at the named event")
    p.add_argument("--align-time", type=ALIGN_TIME, default=None,
                   help="measured time of the --align event, ms or with a unit")
    p.add_argument("--measured-plot", metavar="FILE.png", help="overlay plot")


#: ``--align-time``: a time in the measured curve, ms when a plain number
ALIGN_TIME = opt.quantity("time", -1e3, 1e3, bare_unit="ms")


def add_tolerances(p: argparse.ArgumentParser, rtol_help: str,
                   atol_ratio: float = 1e-2) -> None:
    """``--rtol`` and ``--atol`` of an adaptive integrator (``rtol_help`` says what the
    relative tolerance is and its default; --atol defaults to --rtol × ``atol_ratio``)."""
    lo, hi = opt.RTOL_RANGE
    p.add_argument("--rtol", type=opt.number(lo, hi, what="a tolerance"),
                   default=None, help=f"{rtol_help}, in [{lo:.3g}, {hi:g}] (scipy's "
                   "integrators honour no smaller one)")
    lo, hi = opt.ATOL_RANGE
    p.add_argument("--atol", type=opt.number(lo, hi, what="a tolerance"), default=None,
                   help=f"absolute tolerance, in [{lo:g}, {hi:g}] (default: --rtol × "
                   f"{atol_ratio:g})")
    p.add_argument("--max-step", type=MAX_STEP, default=None,
                   help="largest step of the adaptive integrator, s or with a unit "
                   "('0.1 ms'; default: none)")
    p.add_argument("--t-out", type=opt.times, default=None, metavar="TIMES",
                   help="explicit output times: start:step:stop ('0:0.001:0.03', "
                   "'0:1ms:30ms') or a comma list ('0,5ms,12ms'); the run ends at the last "
                   "one unless --t-end is given")


#: ``--max-step``: a positive time up to :data:`~toggledyn.cli_options.MAX_T_END_S`
MAX_STEP = opt.quantity("time", 0.0, opt.MAX_T_END_S, lo_open=True)


def add_t_end(p: argparse.ArgumentParser) -> None:
    """``--t-end``: a positive time up to :data:`~toggledyn.cli_options.MAX_T_END_S`."""
    p.add_argument("--t-end", type=T_END, default=None, help="end time, s or with a unit "
                   f"('20 ms'; default: the model's; {opt.MIN_T_END_S:g} … "
                   f"{opt.MAX_T_END_S:g} s)")


#: ``--t-end``: from a nanosecond to :data:`~toggledyn.cli_options.MAX_T_END_S`
T_END = opt.quantity("time", opt.MIN_T_END_S, opt.MAX_T_END_S)


def cmd_torque(args: argparse.Namespace) -> int:
    """Quasi-static drive torque over the operation's range (θ' = 0)."""
    import numpy as np

    import toggledyn as td
    from toggledyn.dynamics.inverse import quasi_static_torque

    check_outputs(args)
    mech = load_model_arg(args.model, args.operation)
    dyn = td.Dynamics(mech, args.operation)
    op = dyn.op
    unit = "rad" if dyn.system.drive_kind == "revolute" else "m"
    conv = math.degrees if unit == "rad" else (lambda v: v * 1e3)
    start = op.theta0 if args.start is None else _coordinate(args.start, "--from", dyn)
    if args.end is not None:
        end = _coordinate(args.end, "--to", dyn)
        if end == start:
            raise OptionError(f"--to equals the start ({_fmt_theta(start, unit)}): give "
                              "two different positions")
    else:
        stops = [s.value for s in op.stops if s.output == "theta"]
        if stops:
            end = stops[0]
        else:
            d = math.copysign(1.0, dyn.M(start) or 1.0)
            span = math.pi if unit == "rad" else 2.0 * dyn.path.scale
            lo, hi = (start, start + span) if d > 0 else (start - span, start)
            dyn.path.scan(lo, hi)
            rlo, rhi = dyn.path.range()
            end = rhi if d > 0 else rlo
    end, stopped_by = _limit_to_stops(dyn, start, end)
    res = quasi_static_torque(dyn, start, end, n=args.n, friction=args.friction)
    d = math.copysign(1.0, end - start)
    along = res.torque_virtual_work * d
    k = int(np.argmax(along))
    tunit = "N*m" if unit == "rad" else "N"
    cu = "deg" if unit == "rad" else "mm"
    summary = {
        "model": mech.name, "operation": op.name, "friction": args.friction,
        "theta_from": start, "theta_to": end, "coordinate_unit": unit,
        "torque_unit": tunit,
        "max_required_torque": max(float(along[k]), 0.0),
        "theta_at_max_required": float(res.theta[k]),
        "methods_disagreement_rel": res.max_disagreement_rel,
        "range_limited_by_stop": stopped_by,
        "theta": res.theta.tolist(), "torque": res.torque_virtual_work.tolist(),
    }
    if args.plot:
        from toggledyn.report.plots import plot_torque, save

        save(plot_torque(res, direction=d), args.plot)
    if args.json:
        print(dumps_json(summary))
        return 0
    print(f"model      {mech.name}   operation {op.name}   friction: {args.friction}")
    print(f"quasi-static drive torque along the motion ({tunit}; positive = the drive must "
          "push, negative = the springs drive the mechanism)")
    if stopped_by:
        print(f"range      {conv(start):.4f} -> {conv(end):.4f} {cu}: ends at hard stop "
              f"{stopped_by} (positions past it are unreachable)")
    print(f"{'theta [' + cu + ']':>14} {'torque':>14}")
    step = max(1, len(res.theta) // 20)
    for i in sorted(set(range(0, len(res.theta), step)) | {len(res.theta) - 1}):
        print(f"{conv(res.theta[i]):14.4f} {along[i]:14.6g}")
    if along[k] > 0:
        print(f"minimum torque required to operate: {along[k]:.6g} {tunit} "
              f"(at theta = {conv(res.theta[k]):.4f} {cu})")
    else:
        print("the springs drive the mechanism over the whole range: no drive torque needed "
              f"(least margin {-along[k]:.6g} {tunit} at theta = {conv(res.theta[k]):.4f} {cu})")
    print(f"virtual work vs matrix method: max relative difference "
          f"{res.max_disagreement_rel:.2e}")
    return 0


def _limit_to_stops(dyn: Any, start: float, end: float, n: int = 721
                    ) -> tuple[float, str | None]:
    """The torque range [start, end] cut at the first hard stop the motion meets: the
    positions past a stop are unreachable.  Returns (end, name of that stop or None).
    A latch not yet armed at the start (outside its allowed range) is passed freely."""
    import numpy as np

    from toggledyn.errors import ModelError
    from toggledyn.kinematics.channels import evaluator
    from toggledyn.model.channels import parse_output

    stops = list(dyn.mech.hard_stops)
    if not stops or end == start:
        return end, None
    thetas = np.linspace(start, end, n)
    states = dyn.path.states(thetas)
    best, name = end, None
    for hs in stops:
        try:
            ch = parse_output(dyn.mech, hs.output, f"hard stop {hs.name}")
            f = evaluator(ch, dyn.system)
            needs_fe = ch.kind == "spring"
            vals = np.array([f(ks, 0.0, dyn.forces.evaluate(ks, 0.0) if needs_fe else None)
                             for ks in states])
        except (KeyError, ToggledynError):
            continue  # a channel of another assembly: not this motion's stop
        for lim, side in ((hs.min, -1.0), (hs.max, 1.0)):
            if lim is None:
                continue
            g = side * (vals - lim)  # > 0: past the stop
            tol = 1e-9 * max(1.0, abs(lim))
            if g[0] > tol:
                if hs.latch:
                    continue
                raise ModelError(f"the start of the range is past the stop ({hs.output} = "
                                 f"{vals[0]:.6g}, limit {lim:.6g}); start inside the stops "
                                 "with --from", f"hard stop {hs.name}")
            past = np.nonzero(g > tol)[0]
            if past.size == 0:
                continue
            k = int(past[0])
            g0, g1 = float(g[k - 1]), float(g[k])
            th = float(thetas[k - 1] + (thetas[k] - thetas[k - 1]) * (-g0) / (g1 - g0))
            if abs(th - start) < abs(best - start):
                best, name = th, hs.name
    return best, name


def _coordinate(c: opt.Coordinate, option: str, dyn: Any) -> float:
    """The ``--from`` / ``--to`` coordinate in SI, within one turn (or twice the
    mechanism's size for a sliding drive) of the operation's start."""
    revolute = dyn.system.drive_kind == "revolute"
    v = c.to_si(revolute, option)
    th0 = dyn.op.theta0
    span = 2 * math.pi if revolute else 2.0 * dyn.path.scale
    if abs(v - th0) > span:
        unit = "rad" if revolute else "m"
        raise OptionError(
            f"{option} {shorten(c.text)}: {_fmt_theta(v, unit)} is more than "
            f"{_fmt_theta(span, unit)} from the operation's start {_fmt_theta(th0, unit)}; "
            f"give a position within {_fmt_theta(th0 - span, unit)} … "
            f"{_fmt_theta(th0 + span, unit)}")
    return v


def _add_torque(p: argparse.ArgumentParser) -> None:
    _add_model(p)
    p.add_argument("--from", dest="start", type=opt.coordinate, default=None,
                   help="start coordinate in deg (mm for a sliding coordinate), or with a "
                   "unit ('30 deg', '12 mm'); default θ0")
    p.add_argument("--to", dest="end", type=opt.coordinate, default=None,
                   help="end coordinate in deg (mm), or with a unit; default: the "
                   "operation's theta stop")
    p.add_argument("--n", type=opt.integer(2, opt.MAX_POSITIONS, "a number of positions"),
                   default=181, help=f"number of positions (2 … {opt.MAX_POSITIONS})")
    p.add_argument("--friction", choices=("coupled", "off"), default="coupled")
    p.add_argument("--json", action="store_true")
    p.add_argument("--plot", metavar="FILE.png")


# ------------------------------------------------------------------ draw, animate
def cmd_draw(args: argparse.Namespace) -> int:
    """Draw the mechanism: its drawing position and the start of each operation (PNG, SVG,
    PDF)."""
    from toggledyn.report.draw import draw_figure
    from toggledyn.report.plots import save

    mech = load_model_arg(args.model)
    out = args.output or f"{mech.name}-drawing.png"
    _check_suffix(out, ("png", "svg", "pdf"))
    ops = None if args.operation is None else [mech.operation(args.operation).name]
    fig = draw_figure(mech, operations=ops, dimensions=args.dimensions)
    save(fig, out)
    print(f"drawing    {out}")
    return 0


def _check_suffix(path: str, allowed: tuple[str, ...]) -> None:
    from pathlib import Path

    suffix = Path(path).suffix.lstrip(".").lower()
    if suffix not in allowed:
        raise ToggledynError(f"{path}: cannot write a .{suffix or '(no suffix)'} file; name it "
                 + " or ".join(f".{a}" for a in allowed))


def _add_draw(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", help="model file (.toml) or bundled example name")
    p.add_argument("--operation", default=None,
                   help="draw the drawing position and the start of this operation only "
                   "(default: the start of every operation)")
    p.add_argument("--dimensions", action="store_true",
                   help="add link lengths and ground-point coordinates (mm)")
    p.add_argument("-o", "--output", metavar="FILE.{png,svg,pdf}", default=None,
                   help="output file (default: MODEL-drawing.png)")


def cmd_animate(args: argparse.Namespace) -> int:
    """Animate a simulated operation (GIF, MP4 or HTML) with travel and energy bars."""
    import toggledyn as td
    from toggledyn.report.animate import animate

    mech = load_model_arg(args.model)
    op = mech.operation(args.operation)
    out = args.output or f"{mech.name}-{op.name}.gif"
    _check_suffix(out, ("gif", "mp4", "html"))
    # bad settings and a missing encoder are reported before simulating
    for name, value, ok in (("--fps", args.fps, args.fps > 0),
                            ("--speed", args.speed, args.speed is None or args.speed > 0),
                            ("--frames", args.frames, args.frames is None or args.frames >= 1),
                            ("--dpi", args.dpi, args.dpi > 0)):
        if not ok:
            raise ToggledynError(f"{name} must be positive, got {value!r}")
    if out.lower().endswith(".mp4"):
        from toggledyn.report.animate import encoder

        encoder("mp4")
    res = td.simulate(mech, op, t_end=args.t_end)
    animate(mech, res, path=out, fps=args.fps, speed=args.speed, n_frames=args.frames,
            dpi=args.dpi)
    print(f"animation  {out}  ({res.operation}: {res.status}, t_end {res.t_end * 1e3:.2f} ms)")
    return 0


def _add_animate(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", help="model file (.toml) or bundled example name")
    p.add_argument("--operation", default=None, help="operation name (default: first)")
    p.add_argument("--speed", type=float, default=None,
                   help="simulated seconds per second of animation: 1 real time, 0.1 "
                   "slowed ten times (default: the whole motion in 4 s)")
    p.add_argument("--fps", type=float, default=25.0, help="frames per second (25)")
    p.add_argument("--frames", type=int, default=None,
                   help="number of frames (overrides --speed)")
    p.add_argument("--dpi", type=float, default=80.0, help="resolution of the frames (80)")
    p.add_argument("--t-end", type=float, default=None, help="end time in s (default: model's)")
    p.add_argument("-o", "--output", metavar="FILE.{gif,mp4,html}", default=None,
                   help="output file (default: MODEL-OPERATION.gif); .mp4 needs ffmpeg")


def _add_examples(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true")


def _validate_command() -> Command:
    from toggledyn.validate.cli import add_validate_arguments, cmd_validate

    return cmd_validate, add_validate_arguments


def _breaker_commands() -> dict[str, Command]:
    from toggledyn.breaker.cli import add_breaker_arguments, cmd_close, cmd_open, cmd_sequence

    return {"close": (cmd_close, add_breaker_arguments),
            "open": (cmd_open, add_breaker_arguments),
            "sequence": (cmd_sequence, lambda p: add_breaker_arguments(p, sequence=True))}


def _report_command() -> Command:
    from toggledyn.report.report_cli import add_report_arguments, cmd_report

    return cmd_report, add_report_arguments


COMMANDS: dict[str, Command] = {
    "examples": (cmd_examples, _add_examples),
    "compile": (cmd_compile, lambda p: None),
    "run": (cmd_run, _add_run),
    "torque": (cmd_torque, _add_torque),
    "draw": (cmd_draw, _add_draw),
    "animate": (cmd_animate, _add_animate),
    "validate": _validate_command(),
    **_breaker_commands(),
    "report": _report_command(),
}


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line: ``toggledyn run: error: ... (see
    'toggledyn run --help')``, exit status 2."""

    def error(self, message: str) -> NoReturn:
        msg = for_terminal(_shorten_words(message), keep_newlines=False)
        hint = _unit_hint(message)
        self.exit(2, f"{self.prog}: error: {msg}{hint} (see '{self.prog} --help')\n")


def _unit_hint(message: str) -> str:
    """A hint when a unit was given as a word of its own (``--t-end 20 ms``)."""
    m = re.match(r"unrecognized arguments: (\S+)", message)
    if m:
        from toggledyn.model.units import registry

        with contextlib.suppress(Exception):
            if len(m.group(1)) < 12 and registry().parse_units(m.group(1)) is not None:
                return ("; write a value and its unit as one argument, e.g. "
                        f"'20 {m.group(1)}' or 20{m.group(1)}")
    return ""


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="toggledyn", description="Dynamics of spring-operated toggle mechanisms.")
    from toggledyn import __version__

    parser.add_argument("--version", action="version", version=f"toggledyn {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (fn, add) in COMMANDS.items():
        p = sub.add_parser(name, help=(fn.__doc__ or "").strip().splitlines()[0])
        add(p)
        p.set_defaults(func=fn)
    from toggledyn.study_cli import add_study_parser

    add_study_parser(sub)
    return parser


def _progress_to_stderr() -> None:
    """Show the library's progress notes (e.g. a first-run compile) on stderr."""
    import logging

    log = logging.getLogger("toggledyn")
    if not any(getattr(h, "_toggledyn_cli", False) for h in log.handlers):
        h = logging.StreamHandler(sys.stderr)
        h.setFormatter(logging.Formatter("toggledyn: %(message)s"))
        h._toggledyn_cli = True  # type: ignore[attr-defined]
        log.addHandler(h)
    log.setLevel(logging.INFO)


#: Longest error message printed, characters (a longer one is cut).
MAX_MESSAGE = 600


def _shorten_words(text: str) -> str:
    """``text`` with every word longer than 80 characters cut (a million-character
    name echoed into a message), and the whole at most :data:`MAX_MESSAGE`."""
    out = re.sub(r"\S{81,}", lambda m: shorten(m.group(0)), text)
    return shorten(out, MAX_MESSAGE)


def error_line(exc: BaseException) -> str:
    """The one line printed for an error: control characters escaped, long values cut."""
    text = str(exc) or type(exc).__name__
    return for_terminal(_shorten_words(" ".join(text.split())), keep_newlines=False)


class _TerminalSafe:
    """A text stream that escapes control characters (a name with ESC or BEL) before
    they reach the terminal; newlines and tabs pass."""

    def __init__(self, stream: TextIO) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        self._stream.write(for_terminal(text))
        return len(text)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


class Terminated(BaseException):
    """Raised in the main thread by SIGTERM, so that ``finally`` blocks run: temporary
    files are removed and worker processes stopped."""


@contextlib.contextmanager
def _signals() -> Iterator[None]:
    """SIGTERM raises :class:`Terminated` while a command runs (main thread only)."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: object) -> None:
        raise Terminated

    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


#: Options that take a quantity, and the unit words that may follow their number as a
#: separate argument (``--t-end 20 ms``).
QUANTITY_OPTIONS = frozenset({"--dt", "--t-end", "--align-time", "--from", "--to",
                              "--step", "--tol-angle"})
UNIT_WORDS = frozenset({"s", "ms", "us", "µs", "ns", "min", "deg", "degree", "degrees",
                        "rad", "mrad", "m", "mm", "cm", "um", "µm", "in", "inch"})


def join_units(argv: Sequence[str]) -> list[str]:
    """``argv`` with a quantity option's number and a following unit word joined into
    one value (``--t-end 20 ms`` → ``--t-end '20 ms'``)."""
    out = list(argv)
    i = 0
    while i + 2 < len(out):
        if out[i] in QUANTITY_OPTIONS and out[i + 2] in UNIT_WORDS:
            try:
                float(out[i + 1])
            except ValueError:
                pass
            else:
                out[i + 1:i + 3] = [f"{out[i + 1]} {out[i + 2]}"]
        i += 1
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``); returns the exit
    status: 0 done, 1 a stated tolerance exceeded (validate), 2 bad input, 130
    interrupted, 143 terminated."""
    try:
        args = build_parser().parse_args(join_units(sys.argv[1:] if argv is None else argv))
    except SystemExit as exc:  # --help, --version, or an argument error (printed)
        return int(exc.code or 0) if not isinstance(exc.code, str) else 2
    _progress_to_stderr()
    out = sys.stdout
    sys.stdout = _TerminalSafe(out)  # type: ignore[assignment]
    try:
        with _signals():
            return int(args.func(args))
    except ToggledynError as exc:
        print(f"toggledyn: error: {error_line(exc)}", file=sys.stderr)
        return 2
    except UnicodeDecodeError as exc:  # a file that is not text, found past the checks
        print(f"toggledyn: error: a file is not UTF-8 text (byte 0x{exc.object[exc.start]:02x}"
              f" at offset {exc.start}); save it as UTF-8", file=sys.stderr)
        return 2
    except OSError as exc:  # a file the checks could not foresee (disk full, vanished)
        where = f" {shorten(exc.filename)!r}" if getattr(exc, "filename", None) else ""
        print(f"toggledyn: error: cannot use the file{where}: {exc.strerror or exc}",
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("toggledyn: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print("toggledyn: terminated", file=sys.stderr)
        return 143
    finally:
        sys.stdout = out
        with contextlib.suppress(OSError, ValueError):
            out.flush()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
