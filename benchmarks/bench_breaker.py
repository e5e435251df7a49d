"""Timing of the reference breaker: one closing and one opening with coupled friction,
contacts and impacts (median of several runs), and the cost of one study design.

    python benchmarks/bench_breaker.py [--runs 3]

The independent engine of the validation issue (Exudyn) has no model of the compliant
contacts, cages and latches here, so no ratio against it is printed; the ratio printed
is against the same closing with friction off, run in the same process.
"""

from __future__ import annotations

import argparse
import statistics
import time

import toggledyn as td
from toggledyn.breaker.results import breaker_results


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
    t_off, _ = _time(lambda: td.simulate(mech, "close", friction="off"), args.runs)
    t_cl, r = _time(lambda: td.simulate(mech, "close", friction="coupled"), args.runs)
    t_op, _ = _time(lambda: td.simulate(mech, "open", friction="coupled"), args.runs)
    b = breaker_results(r, mech)  # type: ignore[arg-type]
    print(f"closing, coupled friction: median {t_cl:.2f} s over {args.runs} runs "
          f"({len(r.t)} samples, {len(r.events)} events)")  # type: ignore[attr-defined]
    print(f"closing, friction off:     median {t_off:.2f} s (coupled/off = {t_cl / t_off:.2f})")
    print(f"opening, coupled friction: median {t_op:.2f} s")
    print(f"closing time {b.closing_time_s * 1e3:.2f} ms, touch speed "
          f"{b.contact_speed_at_touch_m_s:.3f} m/s, books closed to {b.closure_residual_rel:.1e}")
    per_design = t_cl
    print(f"projected 10,000-sample Monte Carlo on 2 cores: {10000 * per_design / 2 / 3600:.1f} h "
          f"(target 60 s: {per_design / (2 * 60 / 10000) :.0f}x too slow)")


if __name__ == "__main__":
    main()
