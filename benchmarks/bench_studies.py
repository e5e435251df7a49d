"""Timing of the bundled breaker studies against the design targets (issue 6): the
least-energy optimization (target 30 s) and the 10,000-sample Monte Carlo (target 60 s
on 2 cores), the latter measured on its first N samples and projected.

    python benchmarks/bench_studies.py [--samples 40] [--workers 2] [--skip-optimize]

Each study runs into a fresh SQLite file in a temporary folder (nothing is reused).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from toggledyn.design.study import load_study, run_study

STUDIES = Path(__file__).resolve().parents[1] / "src" / "toggledyn" / "examples" / "studies"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=40)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--skip-optimize", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        if not args.skip_optimize:
            st = load_study(STUDIES / "breaker-least-energy.toml")
            t0 = time.perf_counter()
            res = run_study(st, workers=1, store=Path(tmp) / "opt.sqlite", progress=False)
            dt = time.perf_counter() - t0
            opt = res.summary["optimum"]
            print(f"optimization: {len(res.records)} designs in {dt:.1f} s (target 30 s); "
                  f"optimum {opt['inputs']} objective {opt['objective']:.4f} J")
        st = load_study(STUDIES / "breaker-reliability.toml")
        t0 = time.perf_counter()
        res = run_study(st, workers=args.workers, store=Path(tmp) / "mc.sqlite",
                        progress=False, limit=args.samples)
        dt = time.perf_counter() - t0
        n = len(res.records)
        total = st.config["n"] if hasattr(st, "config") and "n" in st.config else 10000
        print(f"Monte Carlo: {n} samples in {dt:.1f} s on {args.workers} workers; "
              f"projected {total} samples: {dt / max(n, 1) * total / 3600:.2f} h (target 60 s)")


if __name__ == "__main__":
    main()
