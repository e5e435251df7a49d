"""toggledyn against Exudyn with coupled joint friction, at matched accuracy.

Run:  python benchmarks/bench_vs_exudyn_friction.py [--repeat N] [--accuracy RAD]
                                                     [--budget S]

Exudyn has no reaction-dependent Coulomb friction; the converter adds it through user
functions that read Exudyn's own Lagrange multipliers (``ExudynSettings.friction =
"implicit"``: the loads of the current Newton iterate).  For every bundled
single-assembly example with its joint friction, up to its first stop or impact:

1. the reference: toggledyn's exact engine at rtol 1e-13 with coupled friction;
2. Exudyn at three fixed steps: its largest body-angle error against the reference,
   the observed order of convergence p and the step h* = h (accuracy / error)^(1/p)
   (× 0.9) that meets ``--accuracy`` (default 1e-6 rad).  Exudyn is then run at h* and
   its error checked, unless its projected wall time (time per step at the smallest
   step tried × steps) exceeds ``--budget`` seconds: then the projected time is
   reported and marked ``proj`` (``fail`` when Exudyn's solver gives up at h*: the
   projection is reported);
3. toggledyn's compiled route (``engine.simulate_operation``, coupled friction) at the
   loosest kernel rtol whose recorded angles meet the accuracy: one call with fresh
   tables (a new geometry) and one on cached tables (another design of the same
   geometry), medians of ``--repeat``.

Prints Exudyn's time at matched accuracy over toggledyn's, in one process on a shared
machine: compare the ratios, not absolute numbers across machines.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_vs_exudyn import N_OUT, _angle_error, _compiled

import toggledyn as td
from toggledyn.validate import exudyn_version
from toggledyn.validate.compare import _first_end
from toggledyn.validate.exudyn_model import ExudynSettings, build

PROBE_STEPS = (2e-5, 1e-5, 5e-6)


def bench(name: str, repeat: int, accuracy: float, budget: float) -> dict[str, object]:
    """One example's row (see the module docstring)."""
    mech = td.load_model(name)
    t_end, reason = _first_end(td.simulate(mech))
    if reason != "t_end":
        t_end *= 1 - 1e-9
    ref_res = td.simulate(mech, t_end=t_end, stops=(),
                          integrator=td.Adaptive(rtol=1e-13, atol=1e-15, n_out=N_OUT))
    names = ["theta"] + [f"body.{b.name}.angle" for b in mech.bodies]
    t_ref = ref_res.t
    ref = {n: ref_res[n] for n in names}
    dyn = td.Dynamics(mech)

    def run_exu(h: float):  # type: ignore[no-untyped-def]
        return build(mech, settings=ExudynSettings(step=h, step_multiple=N_OUT - 1,
                                                   friction="implicit"),
                     dynamics=dyn).run(t_end)

    probes = []
    for h in PROBE_STEPS:
        t0 = time.perf_counter()
        x = run_exu(h)
        wall = time.perf_counter() - t0
        probes.append((x.step, _angle_error(names, t_ref, ref, x.t, x.__getitem__), wall,
                       x.n_steps))
    (h1, e1, _, _), (h2, e2, w2, n2) = probes[-2], probes[-1]
    order = math.log(e1 / e2) / math.log(h1 / h2)
    h_star = 0.9 * h2 * (accuracy / e2) ** (1.0 / order)
    per_step = w2 / n2
    projected = per_step * t_end / h_star
    t_exu, err_exu, exu_steps, how = projected, math.nan, round(t_end / h_star), "proj"
    if projected <= budget:
        import exudyn

        t0 = time.perf_counter()
        try:
            x = run_exu(h_star)
        except exudyn.SolverError:  # its solver gave up at h*: the projection stands
            how = "fail"
        else:
            t_exu = time.perf_counter() - t0
            err_exu = _angle_error(names, t_ref, ref, x.t, x.__getitem__)
            exu_steps, how = x.n_steps, "run"

    r, err_td, t_fresh, t_again, _ = _compiled(mech, t_end, names, t_ref, ref, accuracy,
                                               repeat, friction="coupled")
    return {"model": name, "t_end_ms": t_end * 1e3, "probes": probes, "order": order,
            "h_star": h_star, "exu_steps": exu_steps, "t_exu": t_exu, "err_exu": err_exu,
            "how": how, "rtol": r, "err_td": err_td, "t_fresh": t_fresh,
            "t_again": t_again}


def main() -> None:
    ap = argparse.ArgumentParser(description="toggledyn vs Exudyn with coupled friction")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--accuracy", type=float, default=1e-6, help="angle accuracy, rad")
    ap.add_argument("--budget", type=float, default=120.0,
                    help="longest Exudyn run (s) actually made at the matched step")
    args = ap.parse_args()
    ver = exudyn_version()
    if ver is None:
        raise SystemExit("this benchmark needs Exudyn: pip install '.[validate]'")
    from toggledyn.dynamics.coupled import needs_coupled

    print(f"toggledyn {td.__version__} vs Exudyn {ver} (friction by user functions, "
          f"'implicit'); every body angle within {args.accuracy:g} rad of the reference")
    rows = []
    for name in td.example_names():
        mech = td.load_model(name)
        if needs_coupled(mech, mech.operations[0]):
            print(f"{name:<21} skipped: several coupled assemblies or contacts")
            continue
        b = bench(name, args.repeat, args.accuracy, args.budget)
        rows.append(b)
        probes = ", ".join(f"h {h:.1e}: {e:.2e} rad in {w:.2f} s"
                           for h, e, w, _ in b["probes"])  # type: ignore[attr-defined]
        print(f"{name}: Exudyn {probes}; order {b['order']:.2f}")
    print(f"\n{'example':<21} {'t_end ms':>8} {'exu h*':>9} {'steps':>8} {'exu err':>9} "
          f"{'exu s':>8} {'':>4} {'td rtol':>8} {'td err':>9} {'fresh ms':>9} "
          f"{'again ms':>9} {'exu/fresh':>10} {'exu/again':>10}")
    for b in rows:
        t_exu = float(b["t_exu"])  # type: ignore[arg-type]
        print(f"{b['model']:<21} {b['t_end_ms']:8.2f} {b['h_star']:9.2e} "
              f"{b['exu_steps']:8d} {b['err_exu']:9.2e} {t_exu:8.2f} {b['how']:>4} "
              f"{b['rtol']:8.0e} {b['err_td']:9.2e} {float(b['t_fresh']) * 1e3:9.1f} "
              f"{float(b['t_again']) * 1e3:9.2f} {t_exu / float(b['t_fresh']):10.0f} "
              f"{t_exu / float(b['t_again']):10.0f}")
    if rows:
        print("ratios: median exu/fresh "
              f"{np.median([float(b['t_exu']) / float(b['t_fresh']) for b in rows]):.0f}, "
              "exu/again "
              f"{np.median([float(b['t_exu']) / float(b['t_again']) for b in rows]):.0f}")


if __name__ == "__main__":
    main()
