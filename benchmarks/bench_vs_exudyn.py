"""toggledyn against Exudyn: wall time at matched accuracy, in one process.

Run:  python benchmarks/bench_vs_exudyn.py [--repeat N] [--accuracy RAD]

For every bundled example (friction off), up to its first stop / impact:

1. a reference motion: toggledyn at rtol 1e-13, checked against the Richardson
   extrapolation of Exudyn at two steps (the two must agree far below the accuracy);
2. toggledyn: the loosest adaptive tolerance, Exudyn: the largest fixed step, whose
   every body angle (and θ) stays within ``--accuracy`` (default 1e-6 rad) of the
   reference at all comparison samples;
3. the median wall time of ``--repeat`` runs of each at that setting: toggledyn =
   compile + assemble + integrate + output channels (one ``td.simulate`` call, which
   builds its ``td.Dynamics``; the set-up alone is shown too);
   Exudyn = model build + solve + sensor read-out (toggledyn's assembly of the start
   excluded), and Exudyn's solver alone;
4. the compiled route (``engine.simulate_operation``, what ``toggledyn run`` takes by
   default): ``comp`` = one call with the tables built afresh (a new geometry: tables
   + kernel + the kernel's recording from the tables), ``again`` = one call on the
   cached tables (another design of the same geometry, e.g. a spring change),
   ``kern`` = the kernel's run alone, all at the loosest kernel rtol whose recorded
   angles meet the accuracy.

Prints the ratios Exudyn / toggledyn, Exudyn / compiled route and Exudyn's solver /
kernel.  Timings are wall-clock on a shared machine:
compare the ratios measured in the same run, not absolute numbers across machines.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np

import toggledyn as td
from toggledyn.validate import compare, exudyn_version
from toggledyn.validate.compare import _first_end
from toggledyn.validate.exudyn_model import ExudynSettings, build

N_OUT = 401
RTOLS = (1e-4, 1e-5, 3e-6, 1e-6, 3e-7, 1e-7, 3e-8, 1e-8, 3e-9, 1e-9, 1e-10, 1e-11, 1e-12)
STEPS = (4e-5, 2e-5, 1.4e-5, 1e-5, 7e-6, 5e-6, 3.5e-6, 2.5e-6)


def _median_time(fn: Callable[[], object], repeat: int) -> tuple[float, object]:
    out = fn()  # warm-up
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), out


def _angle_error(names: list[str], t_ref: np.ndarray, ref: dict[str, np.ndarray],
                 t: np.ndarray, get: Callable[[str], np.ndarray]) -> float:
    from scipy.interpolate import CubicSpline

    t, keep = np.unique(t, return_index=True)  # an event time may repeat a sample
    return max(float(np.max(np.abs(CubicSpline(t, get(n)[keep])(t_ref) - ref[n])))
               for n in names)


def _compiled(mech: td.Mechanism, t_end: float, names: list[str], t_ref: np.ndarray,
              ref: dict[str, np.ndarray], accuracy: float, repeat: int,
              friction: str = "off") -> tuple[float, float, float, float, float]:
    """(rtol, angle error rad, median s of one simulate_operation call with fresh
    tables, of one call on the cached tables, of the kernel's run alone on cached
    tables) of the compiled route with ``friction`` at the loosest kernel rtol that
    meets ``accuracy``."""
    from toggledyn.dynamics import engine
    from toggledyn.dynamics.coupled import CoupledSettings

    op = mech.operations[0]

    def run(rtol: float) -> td.SimulationResult:
        res = engine.simulate_operation(
            mech, op, settings=CoupledSettings(rtol=rtol, atol=rtol * 1e-2, n_out=N_OUT),
            friction=friction, t_end=t_end, engine="tabulated")  # the operation's stops
    # (their tables reach the stop: past ±90° of the start for fourbar-toggle), ending
    # at t_end just short of the first stop as the other columns do
        if "fallback" in res.settings:
            raise RuntimeError(f"{mech.name}: {res.settings['fallback']}")
        return res

    for r in RTOLS:
        res = run(r)
        e = _angle_error(names, t_ref, ref, res.t, res.__getitem__)
        if e <= accuracy:
            break
    else:
        raise RuntimeError(f"{mech.name}: the compiled route does not reach {accuracy:g} rad")

    def fresh() -> td.SimulationResult:
        engine._TABLES.clear()  # the tables are part of the call
        return run(r)
    t_comp, _ = _median_time(fresh, repeat)
    t_again, _ = _median_time(lambda: run(r), max(repeat, 20))
    tab = engine.tables_for(mech, op.name, friction=friction)
    p = tab.start(mech, t_end=t_end)._replace(rtol=r, atol=r * 1e-2)
    t_kern, _ = _median_time(lambda: tab.run(p), max(repeat, 20))
    return r, e, t_comp, t_again, t_kern


def bench(name: str, repeat: int, accuracy: float) -> dict[str, float | str]:
    mech = td.load_model(name)
    first = td.simulate(mech, friction="off")
    t_end, reason = _first_end(first)
    if reason != "t_end":
        t_end *= 1 - 1e-9
    ref_res = td.simulate(mech, friction="off", t_end=t_end, stops=(),
                          integrator=td.Adaptive(rtol=1e-13, atol=1e-15, n_out=N_OUT))
    names = ["theta"] + [f"body.{b.name}.angle" for b in mech.bodies]
    t_ref = ref_res.t
    ref = {n: ref_res[n] for n in names}
    check = compare(mech, friction="off", richardson=True, t_end=t_end, n_out=N_OUT)
    ref_vs_exu = check.max_angle_diff_rad
    if ref_vs_exu > 0.1 * accuracy:
        raise RuntimeError(f"{name}: reference and Exudyn's Richardson extrapolation differ by "
                           f"{ref_vs_exu:.2e} rad")

    def run_td(rtol: float) -> td.SimulationResult:
        return td.simulate(mech, friction="off", t_end=t_end, stops=(),
                           integrator=td.Adaptive(rtol=rtol, atol=rtol * 1e-2, n_out=N_OUT))

    def loosest() -> tuple[float, float]:
        for r in RTOLS:
            e = _angle_error(names, t_ref, ref, (res := run_td(r)).t, res.__getitem__)
            if e <= accuracy:
                return r, e
        raise RuntimeError(f"{name}: toggledyn does not reach {accuracy:g} rad")

    rtol, err_td = loosest()
    dyn = td.Dynamics(mech)

    def run_exu(h: float):  # type: ignore[no-untyped-def]
        return build(mech, settings=ExudynSettings(step=h, step_multiple=N_OUT - 1),
                     dynamics=dyn).run(t_end)

    step = err_ex = None
    for h in STEPS:
        x = run_exu(h)
        e = _angle_error(names, t_ref, ref, x.t, x.__getitem__)
        if e <= accuracy:
            step, err_ex = h, e
            break
    if step is None:
        raise RuntimeError(f"{name}: Exudyn does not reach {accuracy:g} rad")
    t_td, _ = _median_time(lambda: run_td(rtol), repeat)  # simulate builds its Dynamics
    t_setup, _ = _median_time(lambda: td.Dynamics(mech), repeat)
    t_ex, xr = _median_time(lambda: run_exu(step), repeat)
    solver = statistics.median([run_exu(step).wall_time_s for _ in range(repeat)])
    rtol_c, err_c, t_comp, t_again, t_kern = _compiled(mech, t_end, names, t_ref, ref,
                                                       accuracy, repeat)
    return {"rtol_comp": rtol_c, "err_comp": err_c, "time_comp": t_comp,
            "time_again": t_again, "time_kern": t_kern,
            "model": name, "t_end_ms": t_end * 1e3, "rtol": rtol, "err_td": err_td,
            "step": xr.step, "n_steps": xr.n_steps, "err_ex": err_ex, "time_td": t_td,
            "time_setup": t_setup,
            "time_ex": t_ex, "time_ex_solver": solver, "ref_check": ref_vs_exu}


def main() -> None:
    ap = argparse.ArgumentParser(description="toggledyn vs Exudyn at matched accuracy")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--accuracy", type=float, default=1e-6, help="angle accuracy, rad")
    args = ap.parse_args()
    ver = exudyn_version()
    if ver is None:
        raise SystemExit("this benchmark needs Exudyn: pip install '.[validate]'")
    print(f"toggledyn {td.__version__} vs Exudyn {ver}; every body angle within "
          f"{args.accuracy:g} rad of the reference; median of {args.repeat} runs")
    print("td = the exact single-assembly engine (td.simulate: exact evaluation at every "
          "step)")
    print(f"{'example':<21} {'t_end ms':>8} {'td rtol':>8} {'td err':>9} {'td ms':>8} "
          f"{'exu step':>9} {'steps':>6} {'exu err':>9} {'exu ms':>8} {'solver ms':>9} "
          f"{'exu/td':>7} {'ref chk':>9}")
    rows = []
    from toggledyn.dynamics.coupled import needs_coupled

    for name in td.example_names():
        mech = td.load_model(name)
        if needs_coupled(mech, mech.operations[0]):
            # the Exudyn builder covers one assembly without compliant contacts
            print(f"{name:<21} skipped: several coupled assemblies or contacts (the Exudyn "
                  "builder models one assembly)")
            continue
        b = bench(name, args.repeat, args.accuracy)
        print(f"{b['model']:<21} {b['t_end_ms']:8.2f} {b['rtol']:8.0e} {b['err_td']:9.2e} "
              f"{b['time_td'] * 1e3:8.1f} {b['step']:9.2e} {b['n_steps']:6d} "
              f"{b['err_ex']:9.2e} {b['time_ex'] * 1e3:8.1f} {b['time_ex_solver'] * 1e3:9.1f} "
              f"{b['time_ex'] / b['time_td']:7.2f} "
              f"{b['ref_check']:9.1e}")
        rows.append(b)
    print("\ncompiled route (engine.simulate_operation, friction off): comp = one call "
          "with fresh tables (a new geometry: tables + kernel + recording), again = one "
          "call on the cached tables (a design of the same geometry, e.g. another spring: "
          "kernel + recording), kern = the kernel's run alone")
    print(f"{'example':<21} {'rtol':>8} {'err':>9} {'comp ms':>8} {'again ms':>8} "
          f"{'kern ms':>8} {'exu ms':>8} {'solver ms':>9} {'exu/comp':>8} {'exu/again':>9} "
          f"{'solv/kern':>9}")
    for b in rows:
        print(f"{b['model']:<21} {b['rtol_comp']:8.0e} {b['err_comp']:9.2e} "
              f"{b['time_comp'] * 1e3:8.1f} {b['time_again'] * 1e3:8.2f} "
              f"{b['time_kern'] * 1e3:8.3f} "
              f"{b['time_ex'] * 1e3:8.1f} {b['time_ex_solver'] * 1e3:9.1f} "
              f"{b['time_ex'] / b['time_comp']:8.2f} {b['time_ex'] / b['time_again']:9.1f} "
              f"{b['time_ex_solver'] / b['time_kern']:9.1f}")


if __name__ == "__main__":
    main()
