"""Timing and statistics of the fit study kind on the reference breaker (issue 15).

    python benchmarks/bench_fit.py [--runs 3] [--workers 2] [--coverage 20]

* Timing: the bundled study ``breaker-fit-closing.toml`` — three parameters
  (``@friction``, the closing spring's preload, the opening dashpot's damping) fitted
  to pole 1's closing travel (501 samples at 10 kHz, 20 µm noise) with coupled friction,
  contacts and impacts on the tabulated engine, from the model's values — run whole as
  ``toggledyn study`` runs it, into a fresh study file each time (nothing reused).
  Prints each run's wall time, the designs evaluated and the estimates against the
  values the curve was made with; then the median (target: 30 s on 2 cores).
* ``--coverage N``: N seeded noise draws on the same noise-free closing curve (made once
  by ``scripts/make_synthetic_travel.py``'s function without noise), each fitted from
  the model's values; counts how often each true value lies inside the reported 95 %
  interval (nominal: 95 % of N) and compares the reported standard errors with the
  spread of the N estimates.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from toggledyn.design.study import load_study, run_study

ROOT = Path(__file__).resolve().parents[1]
STUDY = ROOT / "src" / "toggledyn" / "examples" / "studies" / "breaker-fit-closing.toml"


def _maker() -> object:
    spec = importlib.util.spec_from_file_location("make_synthetic_travel",
                                                  ROOT / "scripts" / "make_synthetic_travel.py")
    assert spec is not None
    assert spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["make_synthetic_travel"] = mod
    spec.loader.exec_module(mod)
    return mod


def timing(runs: int, workers: int) -> None:
    true = _maker().TRUE  # type: ignore[attr-defined]
    times = []
    for i in range(runs):
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            res = run_study(load_study(STUDY), workers=workers, store=Path(d) / "fit.sqlite",
                            progress=False)
            dt = time.perf_counter() - t0
        times.append(dt)
        s = res.summary
        print(f"run {i + 1}: {dt:.2f} s, {s['evaluations']} designs "
              f"({s['evaluations'] - s['profile_evaluations']} for the fit, "
              f"{s['profile_evaluations']} for the cost profiles), converged "
              f"{s['converged']}, engine {s['engine']}, residual RMS {s['rms'] * 1e6:.2f} um")
        if i == 0:
            for path, p in s["parameters"].items():
                print(f"  {path:26s} true {true[path]:10.6g}  fitted {p['value']:10.6g} "
                      f"± {p['stderr']:.3g}  95 % [{p['lower95']:.6g}, {p['upper95']:.6g}]  "
                      f"{p['verdict']}")
    print(f"fit of 3 parameters to one closing curve: median {statistics.median(times):.2f} s "
          f"over {runs} runs, {workers} workers (target 30 s on 2 cores)")


def coverage(n: int, workers: int) -> None:
    mk = _maker()
    true = mk.TRUE  # type: ignore[attr-defined]
    t, clean = mk.synthetic_curve(0, noise_m=0.0, resolution_m=0.0)  # type: ignore[attr-defined]
    sigma = mk.NOISE_M  # type: ignore[attr-defined]
    rng = np.random.default_rng(15)
    inside = dict.fromkeys(true, 0)
    est: dict[str, list[float]] = {p: [] for p in true}
    se: dict[str, list[float]] = {p: [] for p in true}
    text = STUDY.read_text(encoding="utf-8")
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as d:
        for k in range(n):
            x = clean + sigma * rng.standard_normal(len(t))
            csv = Path(d) / "curve.csv"
            csv.write_text("t [s],travel [m]\n" + "\n".join(
                f"{a:.6f},{b:.9e}" for a, b in zip(t, x, strict=True)) + "\n")
            st = Path(d) / "fit.toml"
            st.write_text(text.replace("../curves/vacuum-breaker-close-travel.csv", "curve.csv")
                          .replace("[fit]", "[fit]\nprofile_points = 0"), encoding="utf-8")
            res = run_study(load_study(st), workers=workers, progress=False)
            P = res.summary["parameters"]
            for p, v in true.items():
                inside[p] += P[p]["lower95"] <= v <= P[p]["upper95"]
                est[p].append(P[p]["value"])
                se[p].append(P[p]["stderr"])
            print(f"draw {k + 1:2d}: " + "  ".join(f"{p} {P[p]['value']:.6g} ± "
                                                  f"{P[p]['stderr']:.3g}" for p in true),
                  flush=True)
    print(f"{n} draws in {time.perf_counter() - t0:.0f} s; white noise sd {sigma * 1e6:g} um")
    for p in true:
        ratio = np.std(est[p], ddof=1) / np.mean(se[p])
        print(f"  {p:26s} true value inside the 95 % interval in {inside[p]} of {n}; "
              f"spread of the estimates / mean reported stderr = {ratio:.2f}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--coverage", type=int, default=0, metavar="N")
    args = ap.parse_args()
    timing(args.runs, args.workers)
    if args.coverage:
        coverage(args.coverage, args.workers)


if __name__ == "__main__":
    main()
