"""``toggledyn study STUDY.toml``: run a design study and print its summary.

:func:`add_study_parser` registers the subcommand on an ``argparse`` sub-parser set
(``toggledyn.cli`` wires it in); :func:`cmd_study` runs it.  Results stream into the
study file (default ``STUDY.sqlite`` beside the study file): rerunning the same command
resumes an interrupted study without recomputing finished designs.
"""

from __future__ import annotations

import argparse
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from toggledyn import cli_options as opt
from toggledyn.errors import ModelError, OptionError
from toggledyn.text import dumps_json, echo

#: Most local worker processes ``--workers`` takes.
MAX_WORKERS = 1024
#: A Dask scheduler address: ``tcp://host:port`` (or another Dask protocol), ``host:port``
SCHEDULER = re.compile(r"^((tcp|tls|ws|wss|inproc|ucx)://)?[A-Za-z0-9._\-\[\]:]+$")


def add_study_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``study`` subcommand to ``subparsers`` (from ``add_subparsers()``)."""
    p = subparsers.add_parser(
        "study", help="run a design study (sweep, sensitivity, optimize, minimum-energy, "
                      "montecarlo, fit) defined in a TOML study file",
        description="Run the design study defined in STUDY (see docs/studies.md). Results "
                    "stream into an SQLite study file; rerunning the same command resumes.")
    p.add_argument("study", help="the study file (.toml)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--plot", metavar="DIR", help="write the study's plots (PNG) into DIR")
    p.add_argument("--report", metavar="REPORT.html",
                   help="write the self-contained HTML report of the study")
    p.add_argument("--workers", type=opt.integer(1, MAX_WORKERS, "a number of workers"),
                   metavar="N",
                   help="local worker processes (default: every core; 1 = in-process)")
    p.add_argument("--scheduler", metavar="ADDR",
                   help="run on a Dask cluster, e.g. tcp://10.0.0.5:8786")
    p.add_argument("--store", metavar="PATH",
                   help="the study file to stream into and resume from "
                        "(default: STUDY.sqlite beside STUDY)")
    p.add_argument("--restart", action="store_true",
                   help="discard the results in the study file and start again")
    p.add_argument("--limit", type=opt.integer(0, 10**9, "a number of designs"), metavar="N",
                   help="evaluate at most N new designs, then stop (rerun to continue)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_study)
    return p


def cmd_study(args: argparse.Namespace) -> int:
    """Run the study of ``args`` and print its summary; returns the exit status."""
    from toggledyn.design.study import load_study, run_study

    check_study_options(args)
    if getattr(args, "report", None):  # plotly and matplotlib checked before the study runs
        from toggledyn.report.html import check_dependencies

        check_dependencies()
    study = load_study(args.study)
    store = args.store or study.default_store_path()
    opt.check_output_file(str(store), "--store" if args.store else "the study file")
    result = run_study(study, workers=args.workers, scheduler=args.scheduler, store=store,
                       restart=args.restart, progress=False if args.quiet else None,
                       limit=args.limit)
    plots: list[str] = []
    if args.plot:
        from toggledyn.report.study_plots import save_study_plots

        plots = [str(p) for p in save_study_plots(result, args.plot)]
    report = None
    if getattr(args, "report", None):
        from toggledyn.report.html import study_report_html, write_html

        report = str(write_html(study_report_html(result), args.report))
    if args.json:
        out = result.as_dict()
        out["plots"] = plots
        if report:
            out["report"] = report
        print(dumps_json(out))
        return 0
    for line in format_result(result):
        print(line)
    for p in plots:
        print(f"plot       {p}")
    if report:
        print(f"report     {report}")
    return 0


def check_study_options(args: argparse.Namespace) -> None:
    """The checks of ``study`` before the study file is read: counts, the study path,
    the outputs, the scheduler address and the extras the options need."""
    if args.workers is not None and args.workers < 1:
        raise ModelError(f"--workers must be >= 1, got {args.workers}")
    if args.limit is not None and args.limit < 0:
        raise ModelError(f"--limit must be >= 0, got {args.limit}")
    p = Path(args.study)
    if p.is_dir():
        found = sorted(x.name for x in p.glob("*.toml"))[:5]
        raise OptionError(f"STUDY {echo(args.study)} is a folder; give a study file (.toml)"
                          + (f", e.g. one of {', '.join(found)}" if found else ""))
    if p.exists():  # a missing study file is the loader's to report
        opt.check_input_file(args.study, "STUDY")
    if getattr(args, "store", None) is not None:
        opt.check_output_file(args.store, "--store")
    opt.check_output_dir(getattr(args, "plot", None), "--plot")
    if getattr(args, "plot", None) is not None:
        opt.require_extra("plot", "--plot")
    sched = getattr(args, "scheduler", None)
    if sched is not None:
        if not SCHEDULER.match(sched):
            raise OptionError(f"--scheduler {echo(sched)}: expected a Dask scheduler address "
                              "such as tcp://10.0.0.5:8786")
        if args.workers is not None:
            raise OptionError("--workers and --scheduler exclude each other: the cluster's "
                              "workers run the study")
        opt.require_extra("cluster", "--scheduler")


# ----------------------------------------------------------------------------- text output
def _g(v: Any, digits: int = 6) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "nan"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def _inputs(result: Any, inputs: dict[str, float]) -> str:
    parts = []
    for v in result.study.variables:
        if v.path in inputs:
            parts.append(f"{v.path} = {_g(v.display(inputs[v.path]))}"
                         + (f" {v.unit}" if v.unit else ""))
    return ", ".join(parts)


def _unit(result: Any, name: str) -> str:
    u = result.study.registry.get(name, ("", ""))[0]
    return f" {u}" if u else ""


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h)
              for i, h in enumerate(header)]
    out = ["  ".join(h.rjust(w) for h, w in zip(header, widths, strict=True))]
    out += ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return out


def format_result(result: Any, max_rows: int = 40) -> list[str]:
    """The readable summary of a :class:`~toggledyn.design.study.StudyResult`."""
    s = result.study
    su = result.summary
    lines = [f"study      {s.name}  ({s.kind})  model {s.model}"
             + (f", operation {s.operation}" if s.operation else ""),
             f"designs    {len(result.records)}: {result.evaluated} evaluated now, "
             f"{result.reused} from the study file, {len(result.failed)} failed  "
             f"({result.elapsed_s:.1f} s, {result.runner})"]
    if result.store:
        lines.append(f"store      {result.store}")
    if not result.complete:
        lines.append(f"INCOMPLETE {su.get('message', '')}")
    kind = s.kind
    if kind == "sweep" and result.records:
        names = list(s.responses)
        header = ["#", *(v.label for v in s.variables), *names, "status"]
        rows = []
        for r in result.records[:max_rows]:
            rows.append([str(r.index), *(_g(v.display(r.inputs[v.path])) for v in s.variables),
                         *(_g(r.get(n)) for n in names), r.status])
        lines += _table(header, rows)
        if len(result.records) > max_rows:
            lines.append(f"... {len(result.records) - max_rows} more designs (--json for all)")
        for r in result.failed[:5]:
            lines.append(f"failed     #{r.index}: {r.error}")
    elif kind == "sensitivity" and "normalized" in su:
        lines.append("base       " + _inputs(result, su["base"]["inputs"]))
        for n in s.responses:
            lines.append(f"           {n} = {_g(su['base']['responses'].get(n))}{_unit(result, n)}")
        lines.append(f"normalized sensitivities (dr/dx)*(x/r), central differences, relative "
                     f"step {su['relative_step']:g}:")
        header = ["response", *(v.path for v in s.variables)]
        rows = [[n, *(_g(su["normalized"][n][v.path], 4) for v in s.variables)]
                for n in s.responses]
        lines += _table(header, rows)
        lines.append("derivatives dr/dx (SI):")
        rows = [[n, *(_g(su["derivatives"][n][v.path], 4) for v in s.variables)]
                for n in s.responses]
        lines += _table(header, rows)
    elif kind == "optimize" and "optimum" in su:
        sc = su["scipy"]
        obj = su["objective"]
        its = su.get("iterations", sc["nit"])
        lines.append(f"method     {su['method']}: {sc['message']} ({its} iterations, "
                     f"{su['evaluations']} designs)")
        st, op = su["start"], su["optimum"]
        lines.append(f"start      {obj} = {_g(st['objective'])}{_unit(result, obj)}"
                     f"{'' if st['feasible'] else ' (infeasible)'}  at "
                     f"{_inputs(result, st['inputs'])}")
        lines.append(f"optimum    {obj} = {_g(op['objective'])}{_unit(result, obj)}"
                     f"{'' if op['feasible'] else ' (INFEASIBLE)'}  at "
                     f"{_inputs(result, op['inputs'])}")
        lines.append(f"saving     {_g(su['saving'])}{_unit(result, obj)} "
                     f"({_g(su['saving_pct'], 4)} % of the start)")
        for c in su["constraints"]:
            bound = " and ".join(x for x in (
                None if c["min"] is None else f">= {_g(c['min'])}",
                None if c["max"] is None else f"<= {_g(c['max'])}") if x)
            flag = "ACTIVE" if c["active"] else ("ok" if c["satisfied"] else "VIOLATED")
            lines.append(f"constraint {c['response']} {bound}: {_g(c['value'])}"
                         f"{_unit(result, c['response'])}  {flag}")
        if not su["constraints"]:
            lines.append("constraint none")
        lines.append("active     " + (", ".join(su["active_constraints"]) or "none"))
    elif kind == "minimum-energy" and "factor_bracket" in su:
        lo, hi = su["factor_bracket"]
        springs = ", ".join(su["springs"]) if su["springs"] else "role = 'closing'"
        lines.append(f"springs    {springs}, scaled by {su['mode']}")
        lines.append(f"success    {' and '.join(su['success'])}")
        lines.append(f"factor     least factor that succeeds: {hi:.6g} (fails at {lo:.6g}; "
                     f"bracket width {su['width']:.3g}, tolerance {su['tolerance']:g})")
        e = su.get("closing_spring_energy_J")
        if e:
            lines.append(f"energy     closing springs release {_g(e['hi_ok'])} J at {hi:.6g}, "
                         f"{_g(e['lo_fails'])} J at {lo:.6g}")
        if not su["monotone"]:
            lines.append("warning    an evaluation contradicted fail-below / succeed-above: "
                         "the bracket is the lowest transition seen")
        lines.append(f"searched   {len(su['evaluations'])} designs")
    elif kind == "reliability-design" and "optimum" in su:
        from toggledyn.design.reliability_study import summary_lines

        lines += summary_lines(result)
    elif kind == "montecarlo" and "p_fail" in su:
        ci = su["ci"]
        lines.append(f"success    {' and '.join(su['success'])}")
        lines.append(f"samples    {su['samples']}: {su['failures']} fail"
                     f" ({su['errors']} simulation errors, counted as "
                     f"{'failures' if su['errors_counted_as'] == 'fail' else 'excluded'})")
        lines.append(f"P(fail)    {_g(su['p_fail'], 4)}  {100 * su['confidence']:.0f} % CI "
                     f"[{_g(ci[0], 4)}, {_g(ci[1], 4)}] ({su['ci_method']})")
        header = ["response", "mean", "sd", "min", "p05", "p50", "p95", "max"]
        rows = []
        for n, st in su["statistics"].items():
            if st.get("n"):
                rows.append([n + _unit(result, n), *(_g(st[k], 5) for k in header[1:])])
        lines += _table(header, rows)
        for m in su.get("error_messages", [])[:3]:
            lines.append(f"error      {m}")
    elif kind == "fit" and "parameters" in su:
        lines += format_fit(result)
    return lines


def format_fit(result: Any) -> list[str]:
    """The text summary of a fit study: the estimates with their standard errors and
    intervals, the identifiability verdicts, the correlations and the residuals."""
    su = result.summary
    sc = su["scipy"]
    lines = [f"fit        least squares (trust-region reflective): {sc['message']} "
             f"({'converged' if su['converged'] else 'NOT converged'}; {su['evaluations']} "
             f"designs, engine {su['engine']}, provider {', '.join(su['provider'])})"]
    if su.get("fallbacks"):
        lines.append(f"fallback   {su['fallbacks']} designs ran on the exact engine (the "
                     "tabulated run could not finish them)")
    if su.get("global"):
        g = su["global"]
        lines.append(f"global     differential evolution: {g['nit']} generations, {g['nfev']} "
                     f"designs, cost {_g(g['cost'], 4)}")
    conf = round(100 * su["confidence"])
    header = ["parameter", "start", "estimate", "stderr", f"{conf} % interval", "unit",
              "verdict"]
    rows = []
    by_path = {v.path: v for v in result.study.variables}
    for path, p in su["parameters"].items():
        v = by_path[path]
        rows.append([path, _g(v.display(p["start"])), _g(v.display(p["value"]), 8),
                     _g(v.display(p["stderr"]), 3),
                     f"[{_g(v.display(p['lower95']), 7)}, {_g(v.display(p['upper95']), 7)}]",
                     p["display_unit"] or "-", p["verdict"]])
    lines += _table(header, rows)
    names = list(su["correlation"])
    if len(names) > 1:
        lines.append("correlation")
        short = [f"[{i + 1}]" for i in range(len(names))]
        rows = [[f"[{i + 1}] {a}", *(_g(su["correlation"][a][b], 3) for b in names)]
                for i, a in enumerate(names)]
        lines += _table(["", *short], rows)
    for c in su["curves"]:
        lines.append(f"curve      {c['name']} ({c['channel']}, {c['samples']} samples, "
                     f"provider {c['provider']}{': ' + c['why'] if c['why'] else ''}): "
                     f"RMS {_g(c['rms'], 4)}, max {_g(c['max_abs'], 4)} (SI)")
    lines.append(f"residuals  RMS {_g(su['rms'], 4)}, max {_g(su['max_abs'], 4)} (SI); "
                 f"cost {_g(su['start_cost'], 4)} at the start, {_g(su['cost'], 4)} fitted; "
                 f"Jacobian rank {su['jacobian_rank']} of {len(names)}")
    if su.get("fitted_model"):
        lines.append(f"model      fitted model written to {su['fitted_model']}")
    return lines
