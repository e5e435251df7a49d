"""Convergence of a small, light slider-crank (crank 10 mm, rod 30 mm, 3 g / 2 g / 5 g)
as the adaptive tolerance tightens, against the quadrature reference of
``benchmarks/linkage_references.py`` (numpy/scipy only).

For rtol = 1e-6 … 1e-13 (atol = rtol × 1e-3) it prints the largest angle error of the
crank over ten output times (the run turns the crank from 40° through the slider's
inner dead centre to about 263° in 10 ms), the largest relative error of the crank rate,
the residual of the energy books, the right-hand-side evaluations and the wall time
(median of ``--repeat`` runs).  The table in ``docs/accuracy.md`` comes from here::

    python benchmarks/accuracy_small.py [--repeat 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time

import linkage_references  # the sibling script (benchmarks/ is on sys.path)


def small_slider_crank():  # type: ignore[no-untyped-def]
    """The study's linkage (a few centimetres, grams): (linkage, reference, θ₀ deg)."""
    ref = linkage_references
    sc = ref.SliderCrank(masses=(0.003, 0.002, 0.005), inertias=(2.5e-8, 1.5e-7, 1e-8),
                         k=100.0, L0=0.03, W=(-0.05, 0.0))
    return sc, ref.Reference(sc, math.radians(40.0)), 40.0


def main(argv: list[str] | None = None) -> int:
    import numpy as np

    import toggledyn as td
    from toggledyn.model.loader import model_from_dict

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    sc, ref, th0 = small_slider_crank()
    mech = model_from_dict(sc.model(th0, 0.0, 0.01))
    times = np.linspace(0.0, 0.01, 11)
    rows = []
    for rtol in (1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11, 1e-12, 1e-13):
        walls = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            r = td.simulate(mech, rtol=rtol, atol=rtol * 1e-3, t_out=times, friction="off",
                            stops=())
            walls.append(time.perf_counter() - t0)
        th_err = max(abs(ref.angle_error(t, th)) for t, th in zip(r.t[1:], r.theta[1:],
                                                                    strict=True))
        w_err = max(abs(ref.omega(th) - w) / abs(w) for th, w in zip(r.theta[1:], r.omega[1:],
                                                                     strict=True))
        rows.append({"rtol": rtol, "theta_error_rad": th_err, "omega_error_rel": w_err,
                     "books_rel": r.closure_residual_rel,
                     "closure_tol_m": r.settings["closure_tol_m"],
                     "rhs_evaluations": r.settings["rhs_evaluations"],
                     "wall_s": statistics.median(walls)})
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    print("| rtol | θ error (rad) | θ' error (rel) | books (rel) | closure tol (m) | "
          "evaluations | wall (s) |")
    print("|---|---|---|---|---|---|---|")
    for w in rows:
        print(f"| {w['rtol']:.0e} | {w['theta_error_rad']:.2e} | {w['omega_error_rel']:.2e} | "
              f"{w['books_rel']:.1e} | {w['closure_tol_m']:.1e} | {w['rhs_evaluations']} | "
              f"{w['wall_s']:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
