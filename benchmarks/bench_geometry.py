"""Geometry at full speed (issue 11): the cost of tabulating a new geometry of the
reference breaker's closing, and the per-design time of a geometric study against a
spring study in the same process.

    python benchmarks/bench_geometry.py [--runs 9] [--designs 40] [--studies]

Prints, as medians over ``--runs`` variant geometries (wall and process CPU time, the
kernel already compiled):

* the whole :class:`~toggledyn.dynamics.tabulated.TabulatedOperation` constructor for a
  variant geometry, seeded by the model's tables (as a study builds them) and unseeded;
* the per-design time of ``--designs`` spring designs (closing preload) and of as many
  geometric designs (pivot and pin positions, each a new geometry, so each builds its
  own tables), through the study evaluator, one process, and their ratio;
* with ``--studies``: the bundled geometric studies run whole (toggle-geometry
  optimization, pivot-tolerance Monte Carlo), wall time and per-design time.

On a shared machine the wall times include other processes' load; the CPU times are
this process's.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

import toggledyn as td
from toggledyn.design.execute import ModelEvaluator, evaluate_one
from toggledyn.design.variables import variant
from toggledyn.dynamics.tabulated import TabulatedOperation

STUDIES = Path(__file__).resolve().parents[1] / "src" / "toggledyn" / "examples" / "studies"
RESPONSES = ("latched", "contact_speed_at_touch_m_s", "closing_time_s",
             "closing_spring_energy_J")


def _timed(fn) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    w, c = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - w, time.process_time() - c


def _geometry(rng: np.random.Generator) -> dict[str, float]:
    """A random geometric design: pivot and pin positions within ±0.2 mm (SI)."""
    nominal = {"ground.O1[0]": 0.0637, "ground.O4[0]": 0.08, "ground.O4[1]": -0.05,
               "bodies.link3.points.C[1]": -0.05, "bodies.crank.points.K[1]": 0.0983}
    return {k: v + float(rng.uniform(-2e-4, 2e-4)) for k, v in nominal.items()}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=9)
    ap.add_argument("--designs", type=int, default=40)
    ap.add_argument("--studies", action="store_true")
    args = ap.parse_args()
    mech = td.load_model("vacuum-breaker")
    rng = np.random.default_rng(11)
    base = TabulatedOperation(mech, "close")
    for seeded in (True, False):
        like = base if seeded else None
        ts = []
        for _ in range(args.runs):
            m = variant(mech, _geometry(rng))
            ts.append(_timed(lambda m=m, like=like: TabulatedOperation(m, "close", like=like)))
        print(f"table build, variant geometry, {'seeded' if seeded else 'unseeded'}: "
              f"median {statistics.median(t[0] for t in ts) * 1e3:.1f} ms wall, "
              f"{statistics.median(t[1] for t in ts) * 1e3:.1f} ms CPU "
              f"over {args.runs} geometries (target 50 ms)")
    text = td.example_path("vacuum-breaker").read_text(encoding="utf-8")
    ev = ModelEvaluator(text, "vacuum-breaker", "close", RESPONSES, (("friction", "coupled"),))
    ev.prepare()  # the model's tables and the kernel, as a study does before it starts
    evaluate_one(ev, "warm", {"springs.closing.preload": 1050.0})
    spring = [{"springs.closing.preload": float(p)}
              for p in rng.uniform(950.0, 1150.0, args.designs)]
    geometric = [_geometry(rng) for _ in range(args.designs)]
    per: dict[str, tuple[float, float]] = {}
    for label, designs in (("spring", spring), ("geometric", geometric)):
        engines: Counter[str] = Counter()
        walls, cpus = [], []
        for i, d in enumerate(designs):
            w, c = time.perf_counter(), time.process_time()
            o = evaluate_one(ev, f"{label}{i}", d)
            walls.append(time.perf_counter() - w)
            cpus.append(time.process_time() - c)
            engines[o.engine if o.status == "ok" else f"failed: {o.error}"] += 1
        per[label] = (statistics.median(walls), statistics.median(cpus))
        print(f"{label} study designs: median {per[label][0] * 1e3:.1f} ms wall, "
              f"{per[label][1] * 1e3:.1f} ms CPU per design over {len(designs)}; "
              f"engines {dict(engines)}")
    print(f"geometric / spring per-design time: {per['geometric'][0] / per['spring'][0]:.1f}x "
          f"wall, {per['geometric'][1] / per['spring'][1]:.1f}x CPU "
          "(the coupled engine: about 5.5 s per geometric design)")
    if args.studies:
        from toggledyn.design.study import load_study, run_study

        for name in ("breaker-toggle-geometry.toml", "breaker-pivot-tolerances.toml"):
            st = load_study(STUDIES / name)
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                res = run_study(st, workers=1, store=Path(tmp) / "s.sqlite", progress=False)
                dt = time.perf_counter() - t0
            n = len(res.records)
            print(f"{name}: {n} designs in {dt:.1f} s wall, {dt / n * 1e3:.0f} ms per design "
                  f"(1 process)")
            s = res.summary
            if "optimum" in s:
                print(f"  optimum {s['optimum']['inputs']} objective "
                      f"{s['optimum']['objective']:.4f} J")
            if "p_fail" in s:
                print(f"  P(fail) {s['p_fail']:.4f} CI [{s['ci'][0]:.4f}, {s['ci'][1]:.4f}]")


if __name__ == "__main__":
    main()
