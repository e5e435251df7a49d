"""Wall time of the bundled 10,000-sample Monte Carlo (issue 11: at most 10 s on 2 cores).

Runs ``src/toggledyn/examples/studies/breaker-reliability.toml`` whole, from its study
file into a fresh SQLite file, ``--runs`` times on ``--workers`` local worker processes
(the numba kernel loaded from its cache first, so no run pays the compile), and prints
every run's wall time, the designs per engine and P(fail) with its confidence interval,
then the median wall time.

    python benchmarks/bench_mc.py [--runs 3] [--workers 2] [--samples N]

``--samples N`` runs the first N samples only (``--limit``), for a quick look.  The
machine may be shared: compare two checkouts by running this in each, alternately.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from toggledyn.design.study import load_study, run_study

STUDY = (Path(__file__).resolve().parents[1] / "src" / "toggledyn" / "examples" / "studies"
         / "breaker-reliability.toml")


def _run(workers: int, limit: int | None) -> tuple[float, Any]:
    """One whole run into a fresh study file: (wall s, the StudyResult)."""
    st = load_study(STUDY)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = run_study(st, workers=workers, store=Path(tmp) / "mc.sqlite", progress=False,
                        limit=limit)
        return time.perf_counter() - t0, res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--samples", type=int, default=None)
    args = ap.parse_args()
    _run(1, 5)  # load the kernel's machine code (and compile it, on a fresh install)
    walls = []
    for i in range(args.runs):
        wall, res = _run(args.workers, args.samples)
        walls.append(wall)
        s = res.summary
        lo, hi = s["ci"]
        print(f"run {i + 1}: {wall:6.2f} s wall, {s['samples']} samples on {args.workers} "
              f"workers, engines {res.engines}, P(fail) {s['p_fail']:.4f} "
              f"[{lo:.4f}, {hi:.4f}] ({100 * s['confidence']:.0f} %)", flush=True)
    print(f"median of {args.runs}: {statistics.median(walls):.2f} s wall (target: 10 s on 2 "
          "cores)")


if __name__ == "__main__":
    main()
