"""The cost of a design's tables (issue 11): a fresh table build for every bundled
example, the reference breaker's closing and opening, and a closing variant geometry
seeded by the model's tables (as a geometric study builds them), with the tables'
agreement with the exact provider.

    python benchmarks/bench_tables.py [--runs 15] [--errors]

Prints per case the median (and the minimum) over ``--runs`` builds of
:func:`toggledyn.dynamics.engine.build_tables` (what ``toggledyn run`` and the studies
call), wall and process CPU time, after one warm-up build; with ``--errors`` the
largest :func:`~toggledyn.dynamics.tabulated.table_errors` over every 5th midpoint
(relative to each column block's magnitude; the opening's leaves out 0.15 rad before
its lock-up, where I(θ) grows without bound).  On a shared machine compare two builds
run at the same time, not figures taken at different times.
"""

from __future__ import annotations

import argparse
import statistics
import time

import toggledyn as td
from toggledyn.design.variables import variant
from toggledyn.dynamics import engine
from toggledyn.dynamics.tabulated import TabulatedOperation, table_errors

#: (model, operation or None for the model's first, friction)
CASES = [("slider-crank-toggle", None, "off"), ("fourbar-toggle", None, "off"),
         ("toggle-clamp", None, "off"), ("slider-crank-toggle", None, "coupled"),
         ("vacuum-breaker", "close", "coupled"), ("vacuum-breaker", "open", "coupled")]
#: a geometric variant of the reference breaker (SI): a moved shaft pivot, a longer link
VARIANT = {"ground.O4[0]": 0.0815, "ground.O4[1]": -0.0490,
           "bodies.link3.points.C[1]": -0.0515}


def _timed(fn, runs: int) -> tuple[float, float, float, object]:  # type: ignore[no-untyped-def]
    """Median wall, median CPU, minimum CPU (s) of ``runs`` calls, and the last result."""
    out = fn()
    walls, cpus = [], []
    for _ in range(runs):
        w, c = time.perf_counter(), time.process_time()
        out = fn()
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    return statistics.median(walls), statistics.median(cpus), min(cpus), out


def _worst(tab: TabulatedOperation, near_lockup: float) -> str:
    errs = table_errors(tab, every=5, near_lockup=near_lockup)
    worst = max((v, name, k) for k, e in enumerate(errs) for name, v in e.items())
    return f"  table_errors {worst[0]:.2e} ({worst[1]}, assembly {worst[2]})"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=15)
    ap.add_argument("--errors", action="store_true")
    args = ap.parse_args()
    print(f"{'model':22s} {'operation':9s} {'friction':8s} {'wall ms':>8s} {'CPU ms':>7s} "
          f"{'min CPU':>7s}")
    for name, opn, fr in CASES:
        mech = td.load_model(name)
        op = opn or mech.operations[0].name
        w, c, cmin, tab = _timed(lambda m=mech, o=op, f=fr: engine.build_tables(m, o, friction=f),
                                 args.runs)
        line = f"{name:22s} {op:9s} {fr:8s} {w * 1e3:8.2f} {c * 1e3:7.2f} {cmin * 1e3:7.2f}"
        if args.errors:
            line += _worst(tab, 0.15 if op == "open" else 0.0)  # type: ignore[arg-type]
        print(line, flush=True)
    mech = td.load_model("vacuum-breaker")
    base = engine.build_tables(mech, "close")
    var = variant(mech, VARIANT)
    w, c, cmin, tab = _timed(lambda: engine.build_tables(var, "close", like=base), args.runs)
    line = (f"{'breaker variant':22s} {'close':9s} {'coupled':8s} {w * 1e3:8.2f} "
            f"{c * 1e3:7.2f} {cmin * 1e3:7.2f}  (seeded by the model's tables)")
    if args.errors:
        line += _worst(tab, 0.0)  # type: ignore[arg-type]
    print(line, flush=True)


if __name__ == "__main__":
    main()
