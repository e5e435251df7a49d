"""``toggledyn report MODEL -o report.html``: the self-contained HTML report of a model.

Simulates the model's operations (default: all of them, in order) as ``toggledyn run``
and, for a breaker's closing and opening operations, as ``toggledyn close`` / ``open``
do, then writes :func:`toggledyn.report.html.model_report_html`.  Nothing heavy is
imported until the command runs.
"""

from __future__ import annotations

import argparse
from typing import Any

from toggledyn.errors import ModelError


def add_report_arguments(p: argparse.ArgumentParser) -> None:
    """The ``report`` command's arguments."""
    p.add_argument("model", help="model file (.toml) or bundled example name")
    p.add_argument("--operation", action="append", metavar="NAME",
                   help="operation to simulate (repeat for several; default: every operation "
                        "of the model)")
    p.add_argument("-o", "--output", required=True, metavar="REPORT.html",
                   help="the HTML file to write")
    p.add_argument("--spec", metavar="SPEC.toml",
                   help="tolerance windows for the analyser test report (a file or a bundled "
                        "spec's name, e.g. vacuum-breaker; default the model's "
                        "[breaker.tolerances], if any)")
    p.add_argument("--friction", choices=("coupled", "off"), default="coupled")
    p.add_argument("--margin", action="store_true",
                   help="compute the dynamic margin of a breaker's closing (about eight more "
                        "simulations, a minute)")
    p.add_argument("--validate", action="store_true",
                   help="also compare each operation with Exudyn (toggledyn validate)")
    p.add_argument("--frames", type=int, default=60, metavar="N",
                   help="frames of each animation (default 60)")


def _validation(mech: Any, op: str) -> dict[str, Any]:
    from toggledyn.errors import ToggledynError

    try:
        from toggledyn.validate.compare import compare

        return dict(compare(mech, op).as_dict())
    except (ToggledynError, ImportError) as exc:
        return {"error": str(exc)}


def cmd_report(args: argparse.Namespace) -> int:
    """Write the self-contained HTML report of a model's operations."""
    import toggledyn as td
    from toggledyn.breaker.analyser import analyse, tolerances_of
    from toggledyn.breaker.results import breaker_results, open_positions
    from toggledyn.dynamics.coupled import needs_coupled
    from toggledyn.examples import resolve_model
    from toggledyn.report.html import (
        check_dependencies,
        model_report_html,
        operation_report,
        write_html,
    )

    check_dependencies()
    if not 2 <= args.frames <= 2000:
        raise ModelError(f"--frames must be between 2 and 2000, got {args.frames}")
    if not str(args.output).lower().endswith((".html", ".htm")):
        raise ModelError(f"the report is an HTML file: give -o NAME.html, got {args.output!r}")
    path = resolve_model(args.model)
    mech = td.load_model(path)
    names = args.operation or [o.name for o in mech.operations]
    ops = [mech.operation(n) for n in names]  # unknown names fail here, before simulating
    tol = tolerances_of(mech, args.spec)
    br = mech.breaker
    xo = open_positions(mech) if br is not None else None
    reports = []
    for op in ops:
        kind = br.kind_of(op.name) if br is not None else None
        # a breaker operation: the engine rule of toggledyn.dynamics.engine picks
        dyn = None if needs_coupled(mech, op) else td.Dynamics(mech, op.name)
        r = td.simulate(mech, op, dynamics=dyn, friction=args.friction)
        b = rep = None
        if kind is not None:
            b = breaker_results(r, mech, x_open=xo, kind=kind)
            if args.margin and kind == "closing":
                from dataclasses import replace

                from toggledyn.design.margin import dynamic_margin

                dm = dynamic_margin(mech, friction=args.friction, nominal=b, nominal_result=r,
                                    x_open=xo)
                b = replace(b, dynamic_margin_pct=dm.margin_pct,
                            dynamic_margin_bracket=(dm.bracket.lo_fails, dm.bracket.hi_ok))
            if tol is not None and tol.for_kind(kind) is not None:
                rep = analyse(tol, b, r, br, xo)
        reports.append(operation_report(
            mech, r, breaker=b, analyser=rep, x_open=xo,
            validation=_validation(mech, op.name) if args.validate else None,
            settings={"friction": args.friction}))
    text = model_report_html(mech, reports, source=str(path), margin_asked=args.margin,
                             n_frames=args.frames)
    out = write_html(text, args.output)
    print(f"report     {out}  ({len(text) / 1e6:.1f} MB; operations {', '.join(names)})")
    for o in reports:
        if o.analyser is not None:
            print(f"analyser   {o.analyser.operation}: "
                  f"{'PASS' if o.analyser.passed else 'FAIL'}")
    return 0
