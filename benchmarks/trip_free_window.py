"""The trip-free window of the reference breaker: a trip at every 10 % of the closing
stroke (release to latched), each run on the coupled engine with the main linkage's two
degrees of freedom after the trip.

For each trip it prints the trip instant and travel, whether the contacts had touched,
whether they are open at the end (parted), the parting time, the largest travel, the
peak opening speed, the energy books' closure (J); then, per trip, the wall time, the
accepted integration steps, the right-hand-side evaluations and the events of each
phase (phase 1: the closing up to the trip; phase 2: after it), the impacts and the
joints' stick/slip transitions; then the checks of issue 16 (every trip ends with the
contacts open, books closed to <= 1e-6 J) and the median wall time of a trip.
``--compare FILE.json`` (an earlier ``--json`` output) prints the differences of the
trip results (parted, parting time, max travel, opening speed, books)::

    python benchmarks/trip_free_window.py [--n 10] [--json] [--plot FILE.png]
                                          [--compare BEFORE.json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import toggledyn.examples as examples
from toggledyn.breaker.results import open_positions
from toggledyn.breaker.tripfree import (
    WindowPoint,
    closing_stroke_s,
    format_window,
    trip_free_results,
)
from toggledyn.dynamics.tripfree import Trip, simulate_trip_free
from toggledyn.errors import ToggledynError
from toggledyn.model.loader import load_model
from toggledyn.result import SimulationResult


def run_counts(r: SimulationResult) -> dict[str, object]:
    """Steps, right-hand-side evaluations and events of both phases of a trip-free run,
    its impacts and the stick/slip transitions of its joints."""
    phases = [p or {} for p in r.settings.get("phases", [])]
    kinds = [e.kind for e in r.events]
    return {"steps": [p.get("integration_steps") for p in phases],
            "rhs_evaluations": [p.get("rhs_evaluations") for p in phases],
            "events": [p.get("events") for p in phases],
            "impacts": kinds.count("impact"), "stick": kinds.count("stick"),
            "slip": kinds.count("slip"), "engines": [p.get("engine") for p in phases]}


#: the trip results compared by ``--compare`` (key, unit scale, unit)
COMPARED = (("parted", 1.0, ""), ("parting_time_s", 1e3, "ms"), ("max_travel_m", 1e3, "mm"),
            ("opening_speed_m_s", 1.0, "m/s"), ("peak_opening_speed_m_s", 1.0, "m/s"),
            ("closure_J", 1.0, "J"))


def compare(before: dict, after: list[dict]) -> str:
    """The differences of each trip's results against an earlier ``--json`` output."""
    old = {round(t["fraction"], 6): t for t in before.get("trips", [])}
    rows = ["differences against the earlier run (after − before):"]
    for t in after:
        b = old.get(round(t["fraction"], 6))
        if b is None:
            rows.append(f"  {t['fraction']:4.0%}: not in the earlier run")
            continue
        parts = []
        for key, scale, unit in COMPARED:
            x, y = t.get(key), b.get(key)
            if isinstance(x, bool) or isinstance(y, bool) or x is None or y is None:
                parts.append(f"{key} {y}→{x}")
            else:
                parts.append(f"{key} {(x - y) * scale:+.2e} {unit}".rstrip())
        rows.append(f"  {t['fraction']:4.0%}: " + ", ".join(parts))
    return "\n".join(rows)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=10, help="trips across the stroke (default 10)")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--plot", default=None, help="write the window plot (PNG)")
    ap.add_argument("--compare", default=None,
                    help="an earlier --json output: print the differences of the results")
    a = ap.parse_args()
    mech = load_model(Path(examples.__file__).parent / "vacuum-breaker.toml")
    t0 = time.perf_counter()
    stroke = closing_stroke_s(mech)
    t_stroke = time.perf_counter() - t0
    xo = open_positions(mech)
    pts, walls, failed, counts = [], [], [], []
    for i in range(a.n):
        f = (i + 1) / a.n
        t1 = time.perf_counter()
        try:
            r = simulate_trip_free(mech, Trip("time", f * stroke), x_open=xo)
            pts.append(WindowPoint(f, trip_free_results(r, mech, x_open=xo)))
        except ToggledynError as exc:  # reported, and the check fails
            failed.append(f"{f:.0%}: {exc}")
            print(f"trip at {f:.0%} of the stroke FAILED: {exc}", flush=True)
            continue
        walls.append(time.perf_counter() - t1)
        counts.append(run_counts(r))
        if not a.json:
            c = counts[-1]
            print(f"  {f:4.0%}: parted {pts[-1].result.parted}, books "
                  f"{pts[-1].result.closure_J:.1e} J, {walls[-1]:.1f} s wall, steps "
                  f"{c['steps']}, rhs {c['rhs_evaluations']}, events {c['events']}, impacts "
                  f"{c['impacts']}, stick/slip {c['stick']}/{c['slip']}", flush=True)
    ok_open = all(p.result.parted for p in pts) and not failed
    ok_books = all(p.result.closure_J <= 1e-6 for p in pts)
    if a.plot:
        from toggledyn.report.breaker_plots import plot_trip_free_window
        from toggledyn.report.plots import save

        save(plot_trip_free_window([p.result.trip_time_s * 1e3 for p in pts],
                                   [p.result.max_travel_m * 1e3 for p in pts],
                                   [p.result.parting_time_s * 1e3 for p in pts],
                                   [p.result.parted for p in pts],
                                   stroke_pct=[p.fraction * 100 for p in pts]), a.plot)
    trips = [{"fraction": p.fraction, "wall_s": w, **c, **p.result.as_dict()}
             for p, w, c in zip(pts, walls, counts, strict=True)]
    if a.json:
        print(json.dumps({"stroke_s": stroke, "wall_s": walls, "all_parted": ok_open,
                          "failed": failed,
                          "books_closed": ok_books,
                          "trips": trips}, default=str))
        return 0 if ok_open and ok_books else 1
    print(f"closing stroke (release to latched): {stroke * 1e3:.3f} ms "
          f"(normal closing {t_stroke:.1f} s)")
    print(format_window(pts))
    print("wall per trip [s]: " + " ".join(f"{w:.1f}" for w in walls)
          + f"   median {statistics.median(walls):.1f} s")
    print(f"every trip ends with the contacts open: {ok_open}")
    print(f"books closed to <= 1e-6 J in every trip: {ok_books} (largest "
          f"{max(p.result.closure_J for p in pts):.2e} J)")
    if a.compare:
        print(compare(json.loads(Path(a.compare).read_text()), trips))
    return 0 if ok_open and ok_books else 1


if __name__ == "__main__":
    raise SystemExit(main())
