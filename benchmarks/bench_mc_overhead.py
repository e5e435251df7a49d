"""CPU time per sample of the bundled Monte Carlo (``breaker-reliability.toml``) in one
process, split into the compiled kernel's calls (``simulate`` and ``settle``) and the
rest (the variant and its checks, the start, the responses): issue 11's overhead
around the kernel.

    python benchmarks/bench_mc_overhead.py [--designs 280] [--repeats 4]

Prints the best of ``repeats`` passes over the same designs (ms of CPU per design).
To compare two checkouts, run it in each under the same conditions; to check that
their results agree to the bit, run the study into two files and compare them with
``benchmarks/compare_study_files.py``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import toggledyn.dynamics._kernel as kernel
import toggledyn.dynamics.tabulated as tabulated
from toggledyn.design.study import load_study, montecarlo_sample

STUDY = (Path(__file__).resolve().parents[1] / "src" / "toggledyn" / "examples" / "studies"
         / "breaker-reliability.toml")


class _Timed:
    """The kernel module with its ``simulate`` and ``settle`` timed (CPU s)."""

    def __init__(self) -> None:
        self.cpu = 0.0

    def __getattr__(self, name: str) -> Any:
        f = getattr(kernel, name)
        if name not in ("simulate", "settle"):
            return f

        def timed(*args: Any) -> Any:
            t = time.process_time()
            try:
                return f(*args)
            finally:
                self.cpu += time.process_time() - t
        return timed


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--designs", type=int, default=280)
    ap.add_argument("--repeats", type=int, default=4)
    args = ap.parse_args()
    st = load_study(STUDY)
    ev = st.evaluator()
    designs = [montecarlo_sample(st, i) for i in range(20 + args.designs)]
    for d in designs[:20]:  # tables, kernel load
        ev.evaluate_with_engine(d)
    timed = _Timed()
    tabulated.kern = timed  # type: ignore[assignment]
    best = (float("inf"), 0.0)
    for _ in range(args.repeats):
        timed.cpu = 0.0
        t = time.process_time()
        for d in designs[20:]:
            ev.evaluate_with_engine(d)
        total = (time.process_time() - t) / args.designs * 1e3
        best = min(best, (total, timed.cpu / args.designs * 1e3))
    tabulated.kern = kernel
    print(f"{best[0]:.3f} ms CPU per design: kernel (simulate + settle) {best[1]:.3f} ms, "
          f"the rest {best[0] - best[1]:.3f} ms (best of {args.repeats} passes over "
          f"{args.designs} designs)")


if __name__ == "__main__":
    main()
