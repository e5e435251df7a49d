"""Timing of one closing of the reference breaker with coupled friction, contacts and
impacts: the coupled engine, the compiled engine as every command runs it (kernel
integration, the result recorded by the exact provider) and the bare kernel the design
studies use (median of several runs each, ratios in the same process).

    python benchmarks/bench_breaker.py [--runs 3]

The independent engine of the validation issue (Exudyn) has no model of the compliant
contacts, cages and latches here, so no ratio against it is printed; the ratios are
against the coupled engine's closing, run in the same process.
"""

from __future__ import annotations

import argparse
import statistics
import time

import toggledyn as td
from toggledyn.breaker.results import breaker_results
from toggledyn.design.fast import RTOL, tabulated_for


def _time(fn, runs: int) -> tuple[float, object]:  # type: ignore[no-untyped-def]
    ts, out = [], None
    for _ in range(runs):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    mech = td.load_model("vacuum-breaker")
    def sim(op: str, friction: str, engine: str = "coupled") -> td.SimulationResult:
        return td.simulate(mech, op, friction=friction, engine=engine)

    t_off, _ = _time(lambda: sim("close", "off"), args.runs)
    t_cl, r = _time(lambda: sim("close", "coupled"), args.runs)
    t_op, _ = _time(lambda: sim("open", "coupled"), args.runs)
    sim("close", "coupled", "tabulated")  # the tables, built once per process
    t_rec, rr = _time(lambda: sim("close", "coupled", "tabulated"), args.runs)
    b = breaker_results(r, mech)  # type: ignore[arg-type]
    print(f"coupled engine, closing, coupled friction: median {t_cl:.2f} s over {args.runs} "
          f"runs ({len(r.t)} samples, {len(r.events)} events)")  # type: ignore[attr-defined]
    print(f"coupled engine, closing, friction off:     median {t_off:.2f} s")
    print(f"coupled engine, opening, coupled friction: median {t_op:.2f} s")
    print(f"compiled engine as the commands run it (rtol 1e-9, result recorded by the exact "
          f"provider): closing median {t_rec:.3f} s ({len(rr.t)} samples), "
          f"{t_cl / t_rec:.1f}x the coupled engine")
    print(f"  closing time {b.closing_time_s * 1e3:.3f} ms, touch speed "
          f"{b.contact_speed_at_touch_m_s:.4f} m/s, books closed to {b.closure_residual_rel:.1e}")
    t0 = time.perf_counter()
    tab = tabulated_for(mech, "close")
    t_build = time.perf_counter() - t0

    def start() -> object:
        return tab.start(mech)._replace(rtol=RTOL, atol=RTOL * 1e-3)
    tab.run(start())  # compiles the kernel, or loads it from numba's cache
    runs = max(args.runs, 20)
    t_tab, run = _time(lambda: tab.run(start()), runs)
    touch = next(e for e in run.events if e[0] == "touch")  # type: ignore[attr-defined]
    print(f"tabulated engine (rtol {RTOL:g}): tables built in {t_build:.2f} s; one closing "
          f"median {t_tab * 1e3:.2f} ms over {runs} runs ({run.steps} steps), "  # type: ignore[attr-defined]
          f"{t_cl / t_tab:.0f}x the coupled engine")
    print(f"  touch at {touch[2] * 1e3:.3f} ms, {touch[4]:.4f} m/s")


if __name__ == "__main__":
    main()
