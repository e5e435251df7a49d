"""Per-run cost of the tabulated kernel on the reference breaker (issue 11).

Prints the median CPU time (time.process_time, the machine being shared) of one closing
and one opening of the vacuum-breaker example with coupled friction, contacts and
impacts at the studies' tolerances (rtol 1e-5, atol 1e-8), with the attempted steps
the right-hand-side evaluations (``forces`` calls) and the friction fixed-point
iterations per evaluation of one run (the kernel counts both in ``Work.calls``).
Target: closing ≤ 2 ms.

    python benchmarks/bench_kernel.py [repeats]
"""

from __future__ import annotations

import statistics
import sys
import time

from toggledyn.dynamics.engine import tables_for
from toggledyn.examples import example_path
from toggledyn.model.loader import load_model


def main(repeats: int = 30) -> None:
    """Time ``repeats`` runs of each operation and print the medians (ms CPU)."""
    mech = load_model(example_path("vacuum-breaker"))
    for op in ("close", "open"):
        tab = tables_for(mech, op, friction="coupled")
        p = tab.start(mech)._replace(rtol=1e-5, atol=1e-8)
        w = tab.work()
        run = tab.run(p, w)  # compile / load the machine code
        w.calls[:] = 0
        run = tab.run(p, w)
        calls, iters = int(w.calls[0]), int(w.calls[1])
        times = []
        for _ in range(repeats):
            t0 = time.process_time()
            tab.run(p, w)
            times.append(time.process_time() - t0)
        print(f"{op:5s}: {1e3 * statistics.median(times):7.3f} ms CPU median of {repeats} "
              f"(min {1e3 * min(times):.3f}), status {run.status}, {run.steps} steps, "
              f"{calls} forces calls, {iters / max(calls, 1):.2f} friction iterations per call")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 30)
