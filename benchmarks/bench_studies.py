"""Timing of the bundled breaker studies against the design targets of issue 6: the
least-energy optimization (target 30 s) and the 10,000-sample Monte Carlo of closing
with friction and impacts (target 60 s on 2 cores; issue 11 asks 10 s), each run whole
from its study file as the README's command does, into a fresh SQLite file (nothing is
reused).

    python benchmarks/bench_studies.py [--runs 3] [--workers 2] [--samples N]

Prints every run's wall time and the median.  ``--samples`` times only the first N
Monte Carlo samples (a quick look; the target is for all 10,000).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from toggledyn.design.study import load_study, run_study

STUDIES = Path(__file__).resolve().parents[1] / "src" / "toggledyn" / "examples" / "studies"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--samples", type=int, default=None)
    ap.add_argument("--skip-optimize", action="store_true")
    ap.add_argument("--skip-montecarlo", action="store_true")
    args = ap.parse_args()
    if not args.skip_optimize:
        ts, results = _runs("breaker-least-energy.toml", args.runs, args.workers, None)
        for i, (dt, res) in enumerate(zip(ts, results, strict=True)):
            opt = res.summary["optimum"]
            print(f"optimization run {i + 1}: {len(res.records)} designs in {dt:.1f} s; "
                  f"optimum {opt['inputs']} objective {opt['objective']:.4f} J")
        print(f"optimization: median {statistics.median(ts):.1f} s over {args.runs} runs "
              f"(target 30 s)")
    if not args.skip_montecarlo:
        ts, results = _runs("breaker-reliability.toml", args.runs, args.workers, args.samples)
        for i, (dt, res) in enumerate(zip(ts, results, strict=True)):
            s = res.summary
            print(f"Monte Carlo run {i + 1}: {len(res.records)} samples in {dt:.1f} s on "
                  f"{args.workers} workers; P(fail) {s['p_fail']:.4f} "
                  f"CI [{s['ci'][0]:.4f}, {s['ci'][1]:.4f}]")
        print(f"Monte Carlo: median {statistics.median(ts):.1f} s over {args.runs} runs "
              f"(targets for 10,000 samples on 2 cores: 60 s, issue 6; 10 s, issue 11)")


def _runs(name: str, runs: int, workers: int, limit: int | None) -> tuple[list[float], list]:
    """Wall times and results of ``runs`` runs of a bundled study, each into a fresh
    study file."""
    ts, results = [], []
    for _ in range(runs):
        with tempfile.TemporaryDirectory() as tmp:
            st = load_study(STUDIES / name)
            t0 = time.perf_counter()
            res = run_study(st, workers=workers, store=Path(tmp) / "study.sqlite",
                            progress=False, limit=limit)
            ts.append(time.perf_counter() - t0)
        results.append(res)
    return ts, results


if __name__ == "__main__":
    main()
