"""Four-bars driven through their change points (issue 12, part 2).

Two parts:

* the cases of ``tests/validation/test_change_points.py`` (a parallelogram, a general
  change-point four-bar, a kite and a rhombus driven from the crank; the parallelogram
  and the general linkage from the rocker), each timed as the median of three runs;
* ``--n`` random general change-point four-bars (c − b = a − d, crank the shortest
  link, a few centimetres, grams to a hundred grams, a random spring), each driven
  from the crank and from the rocker through at least two change points, run once.

The reference is the closed-form reduced-coordinate quadrature of
``benchmarks/linkage_references.py`` that the test uses (numpy and scipy only).
Printed per run: status, wall time, right-hand-side evaluations, change-point
events (and the number expected from the crank angle travelled), coordinate
switches, the largest crank-angle error against the reference over the output
samples and the energy-book residual; then a summary (runs, failures, wrong event
counts, the largest error, books and wall time)::

    python benchmarks/change_points.py [--n 20] [--seed 3] [--rtol 2e-13] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time
from types import ModuleType
from typing import Any

import linkage_references  # the sibling script (benchmarks/ is on sys.path)
import numpy as np

import toggledyn as td
from toggledyn.dynamics.guards import Limits


def run_case(T: ModuleType, link: Any, coordinate: str, th0_deg: float, w0: float,
             t_end: float, rtol: float, repeat: int = 1) -> dict[str, Any]:
    """One case: the simulation (median wall time of ``repeat`` runs) and its checks."""
    th0 = math.radians(th0_deg)
    om0 = w0 if coordinate == "O2" else link.velocities(th0)[1][2] * w0
    mech = td.model_from_dict(link.model(th0_deg, om0, t_end, coordinate=coordinate))
    walls, res = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        try:
            res = td.simulate(mech, rtol=rtol, atol=rtol * 1e-2, friction="off", stops=(),
                              t_out=np.linspace(0.0, t_end, 41), limits=Limits(max_wall_s=30))
        except td.ToggledynError as exc:
            return {"status": f"error: {type(exc).__name__}: {exc}"[:200],
                    "wall_s": time.perf_counter() - t0}
        walls.append(time.perf_counter() - t0)
    assert res is not None
    crank = res.channels["body.crank.angle"]
    ref = T.Quadrature(link, th0, w0)
    err = float(np.max(np.abs(ref.errors(res.t[1:], crank[1:]))))
    period = link.change_period
    expected = math.floor(crank[-1] / period) - math.ceil(th0 / period) + 1
    return {"status": res.status, "wall_s": statistics.median(walls),
            "evaluations": res.settings.get("rhs_evaluations"),
            "change_points": sum(e.kind == "change_point" for e in res.events),
            "expected": expected, "switches": sum(e.kind == "switch" for e in res.events),
            "error_rad": err, "books": res.closure_residual_rel}


def random_link(T: ModuleType, rng: np.random.Generator) -> tuple[Any, float]:
    """A random general change-point four-bar and a crank rate that turns it
    monotonically with margin (rad/s)."""
    scale = float(rng.uniform(0.02, 0.1))
    a = float(rng.uniform(0.2, 0.4)) * scale
    c = float(rng.uniform(0.5, 1.0)) * scale
    b = c + float(rng.uniform(0.2, 0.8)) * scale
    d = a + b - c
    m = tuple(float(v) for v in rng.uniform(0.002, 0.1, 3))
    inert = tuple(mi * li * li / 12.0 for mi, li in zip(m, (a, b, c), strict=True))
    link = T.ChangePointFourBar(a=a, b=b, c=c, d=d, masses=m, inertias=inert,
                                k=float(rng.uniform(1.0, 200.0)),
                                L0=float(rng.uniform(0.0, 0.5)) * scale,
                                W=(float(rng.uniform(-1, 1)) * scale,
                                   float(rng.uniform(-1, 1)) * scale))
    th = np.linspace(0.0, 2 * math.pi, 181)
    V = [link.potential(float(x)) for x in th]
    I_min = min(link.inertia(float(x)) for x in th)
    w0 = math.sqrt(2.0 * 3.0 * (max(V) - min(V)) / I_min) + 100.0
    return link, w0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20, help="random linkages (each run twice)")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--rtol", type=float, default=2e-13)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    T = linkage_references
    rows: list[dict[str, Any]] = []
    cases = [("parallelogram", T.PARALLELOGRAM, "O2", 30.0, 0.05),
             ("general", T.GENERAL, "O2", 150.0, 0.06), ("kite", T.KITE, "O2", 30.0, 0.035),
             ("general-from-rocker", T.GENERAL, "O4", 150.0, 0.06),
             ("parallelogram-from-rocker", T.PARALLELOGRAM, "O4", 30.0, 0.03),
             ("rhombus", T.RHOMBUS, "O2", 30.0, 0.03)]
    for name, link, coord, th0, t_end in cases:
        row = {"case": name, **run_case(T, link, coord, th0, 300.0, t_end, args.rtol, 3)}
        rows.append(row)
        if not args.json:
            print(_line(row))
    rng = np.random.default_rng(args.seed)
    for k in range(args.n):
        link, w0 = random_link(T, rng)
        # about 2.3 crank turns at the mean rate
        t_end = 2.3 * 2 * math.pi / w0
        th0 = float(rng.uniform(20.0, 340.0))
        for coord in ("O2", "O4"):
            row = {"case": f"random {k} from {coord}",
                   **run_case(T, link, coord, th0, w0, t_end, args.rtol)}
            rows.append(row)
            if not args.json:
                print(_line(row))
    ok = [r for r in rows if r["status"] == "t_end"]
    summary = {
        "runs": len(rows), "failures": len(rows) - len(ok),
        "wrong_event_count": sum(r["change_points"] != r["expected"] for r in ok),
        "error_max_rad": max((r["error_rad"] for r in ok), default=math.nan),
        "books_max": max((r["books"] for r in ok), default=math.nan),
        "wall_median_s": statistics.median(r["wall_s"] for r in rows),
        "wall_max_s": max(r["wall_s"] for r in rows), "rtol": args.rtol}
    if args.json:
        print(json.dumps({"rows": rows, "summary": summary}, indent=1))
    else:
        print("summary   " + ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}"
                                       for k, v in summary.items()))
    return 0


def _line(r: dict[str, Any]) -> str:
    if r["status"] != "t_end":
        return f"{r['case']:<28} {r['status']}"
    return (f"{r['case']:<28} wall {r['wall_s']:6.3f} s  evals {r['evaluations']:6d}  "
            f"change points {r['change_points']}/{r['expected']}  switches "
            f"{r['switches']:2d}  error {r['error_rad']:.2e} rad  books {r['books']:.2e}")


if __name__ == "__main__":
    raise SystemExit(main())
