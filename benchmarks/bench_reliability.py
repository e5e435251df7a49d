"""Timing of the bundled reliability-design study (issue 17: at most 120 s on 2 cores on
the fast engine), run whole from its study file into a fresh SQLite file, and an
optional brute-force check of its margin curve.

    python benchmarks/bench_reliability.py [--runs 3] [--workers 2] [--mc N] [--subset N]

Prints every run's wall time, simulations, optimum and P(fail), and the median wall
time.  ``--mc N`` runs the study once more with N plain Monte Carlo samples of the
critical preload (``mc_samples``): the curve then also carries the plain Monte Carlo
estimate with its exact binomial interval, printed where it sees failures, beside the
importance-sampling estimate and its standard error.  ``--subset N`` runs it once more
with subset simulation of P(fail) at the optimum (N samples per level, ``subset_samples``),
an estimator that needs no design point.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from toggledyn.design.study import load_study, run_study

STUDY = (Path(__file__).resolve().parents[1] / "src" / "toggledyn" / "examples" / "studies"
         / "breaker-reliability-design.toml")


def _run(workers: int, mc: int = 0, subset: int = 0) -> tuple[float, object]:
    st = load_study(STUDY)
    if mc or subset:
        st = replace(st, config={**st.config, "mc_samples": mc, "subset_samples": subset})
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = run_study(st, workers=workers, store=Path(tmp) / "study.sqlite", progress=False)
        return time.perf_counter() - t0, res


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--mc", type=int, default=0, help="plain Monte Carlo samples (a check)")
    ap.add_argument("--subset", type=int, default=0,
                    help="subset-simulation samples per level (a check)")
    args = ap.parse_args()
    ts = []
    for i in range(args.runs):
        dt, res = _run(args.workers)
        ts.append(dt)
        s = res.summary  # type: ignore[attr-defined]
        o = s["optimum"]
        print(f"run {i + 1}: {dt:.1f} s on {args.workers} workers, {s['simulations']} "
              f"simulations (FORM {s['form']['simulations']}, importance sampling "
              f"{s['importance_sampling']['simulations']}); optimum "
              f"{s['design_variable']} = {o['shown']:.2f} {s['unit']}, "
              f"{s['objective']} = {o['objective']:.3f}, P(fail) = {o['p_fail']:.3g} "
              f"(CoV {o['cov']:.3f}, upper {o['upper']:.3g})")
    if ts:
        print(f"reliability design: median {statistics.median(ts):.1f} s over {args.runs} "
              "runs (target 120 s on 2 cores)")
    if args.mc:
        dt, res = _run(args.workers, args.mc)
        s = res.summary  # type: ignore[attr-defined]
        print(f"with {args.mc} plain Monte Carlo samples: {dt:.1f} s, "
              f"{s['monte_carlo']['evaluations']} more simulations; "
              f"{s['contradictions']} brackets found a failure above a success "
              "(not monotone: counted as failing below it)")
        print(f"{'design':>10} {'IS P(fail)':>11} {'IS se':>9} {'MC P(fail)':>11} "
              f"{'MC 95 % interval':>22}")
        for r in s["curve"]:
            m = r["mc"]
            if m["failures"]:
                print(f"{r['shown']:>10.2f} {r['p_fail']:>11.3g} {r['se']:>9.2g} "
                      f"{m['p_fail']:>11.3g}   [{m['ci'][0]:.3g}, {m['ci'][1]:.3g}]")

    if args.subset:
        dt, res = _run(args.workers, subset=args.subset)
        s = res.summary  # type: ignore[attr-defined]
        ss, o = s["subset_simulation"], s["optimum"]
        print(f"subset simulation at the optimum {ss['design']:.2f} {s['unit']}: P(fail) = "
              f"{ss['p_fail']:.3g} (CoV {ss['cov_independent_chains']:.2f} with the chains "
              f"taken as independent; levels {', '.join(f'{x:.1f}' for x in ss['levels'])}; "
              f"{ss['simulations']} more simulations, {dt:.1f} s) against importance "
              f"sampling {o['p_fail']:.3g} (CoV {o['cov']:.3f})")


if __name__ == "__main__":
    main()
