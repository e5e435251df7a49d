"""Median wall time of one simulation of each bundled example.

Run:  python benchmarks/bench_simulate.py [--repeat N]

Prints, per example and case (engine, integrator and tolerance; friction off or
coupled), the median and spread of N runs, and the set-up (compile + assembly) alone.
``compiled`` is what ``toggledyn run`` does by default (``engine.simulate_operation``,
engine auto: fresh tables of the run's geometry, the compiled kernel, the channels
recorded by the exact kinematics; the tables are cleared before each run so every run
pays for them; ``compiled rk4`` its fixed-step RK4, with coupled and with the paper's
lagged friction); ``adaptive`` and ``rk4`` are the exact single-assembly engine.  Timings are
wall-clock on a shared machine: compare ratios measured in
the same run, not absolute numbers across machines.
"""

from __future__ import annotations

import argparse
import statistics
import time

import toggledyn as td
from toggledyn.dynamics import engine
from toggledyn.dynamics.coupled import CoupledSettings, needs_coupled


def _compiled(mech: td.Mechanism, rtol: float, friction: str) -> None:
    """One run as ``toggledyn run`` makes it, tables built afresh."""
    engine._TABLES.clear()
    op = mech.operations[0]
    res = engine.simulate_operation(
        mech, op, settings=CoupledSettings.of_operation(op, rtol=rtol, atol=rtol * 1e-2),
        friction=friction)
    assert res.settings["engine"] == "tabulated", res.settings.get("tabulated_refused")


def _compiled_rk4(mech: td.Mechanism, friction: str) -> None:
    """One RK4 run (dt = t_end/2000) on the compiled engine, tables built afresh."""
    engine._TABLES.clear()
    res = td.simulate(mech, integrator=td.RK4(), friction=friction, engine="auto")
    assert res.settings["integrator"] == "kernel-rk4", res.settings


def _time(fn, repeat: int) -> list[float]:  # type: ignore[no-untyped-def]
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    print(f"{'example':<22} {'case':<22} {'median ms':>10} {'min ms':>8} {'max ms':>8}")
    loose = td.Adaptive(rtol=1e-8, atol=1e-10)
    for name in td.example_names():
        mech = td.load_model(name)
        if needs_coupled(mech, mech.operations[0]):  # the breaker: bench_breaker.py
            print(f"{name:<22} skipped: several assemblies (benchmarks/bench_breaker.py)")
            continue
        cases = {
            "setup": lambda m=mech: td.Dynamics(m),
            "compiled(1e-11) off": lambda m=mech: _compiled(m, 1e-11, "off"),
            "compiled(1e-11) fric": lambda m=mech: _compiled(m, 1e-11, "coupled"),
            "compiled(1e-8) fric": lambda m=mech: _compiled(m, 1e-8, "coupled"),
            "adaptive(1e-11) off": lambda m=mech: td.simulate(m, friction="off"),
            "adaptive(1e-8) off": lambda m=mech: td.simulate(m, integrator=loose,
                                                              friction="off"),
            "adaptive(1e-11) fric": lambda m=mech: td.simulate(m),
            "adaptive(1e-8) fric": lambda m=mech: td.simulate(m, integrator=loose),
            "rk4(t_end/2000) fric": lambda m=mech: td.simulate(m, integrator=td.RK4()),
            "compiled rk4 fric": lambda m=mech: _compiled_rk4(m, "coupled"),
            "compiled rk4 lagged": lambda m=mech: _compiled_rk4(m, "lagged"),
            "rk4 lagged": lambda m=mech: td.simulate(m, integrator=td.RK4(),
                                                     friction="lagged"),
        }
        for label, fn in cases.items():
            fn()  # warm-up
            ts = _time(fn, args.repeat)
            print(f"{name:<22} {label:<22} {statistics.median(ts) * 1e3:10.1f} "
                  f"{min(ts) * 1e3:8.1f} {max(ts) * 1e3:8.1f}")


if __name__ == "__main__":
    main()
