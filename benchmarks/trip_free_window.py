"""The trip-free window of the reference breaker: a trip at every 10 % of the closing
stroke (release to latched), each run on the coupled engine with the main linkage's two
degrees of freedom after the trip.

For each trip it prints the trip instant and travel, whether the contacts had touched,
whether they are open at the end (parted), the parting time, the largest travel, the
peak opening speed, the energy books' closure (J) and the wall time of the run; then
the checks of issue 16 (every trip ends with the contacts open, books closed to
<= 1e-6 J) and the median wall time of a trip::

    python benchmarks/trip_free_window.py [--n 10] [--json] [--plot FILE.png]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import toggledyn.examples as examples
from toggledyn.breaker.tripfree import closing_stroke_s, format_window, trip_free_window
from toggledyn.errors import ToggledynError
from toggledyn.model.loader import load_model


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=10, help="trips across the stroke (default 10)")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--plot", default=None, help="write the window plot (PNG)")
    a = ap.parse_args()
    mech = load_model(Path(examples.__file__).parent / "vacuum-breaker.toml")
    t0 = time.perf_counter()
    stroke = closing_stroke_s(mech)
    t_stroke = time.perf_counter() - t0
    pts, walls, failed = [], [], []
    for i in range(a.n):
        t1 = time.perf_counter()
        try:
            pts += trip_free_window(mech, [(i + 1) / a.n], stroke_s=stroke)
        except ToggledynError as exc:  # reported, and the check fails
            failed.append(f"{(i + 1) / a.n:.0%}: {exc}")
            print(f"trip at {(i + 1) / a.n:.0%} of the stroke FAILED: {exc}", flush=True)
            continue
        walls.append(time.perf_counter() - t1)
        if not a.json:
            r = pts[-1].result
            print(f"  {(i + 1) / a.n:4.0%}: parted {r.parted}, books {r.closure_J:.1e} J, "
                  f"{walls[-1]:.1f} s", flush=True)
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
    if a.json:
        print(json.dumps({"stroke_s": stroke, "wall_s": walls, "all_parted": ok_open,
                          "failed": failed,
                          "books_closed": ok_books,
                          "trips": [{"fraction": p.fraction, **p.result.as_dict()}
                                    for p in pts]}, default=str))
        return 0 if ok_open and ok_books else 1
    print(f"closing stroke (release to latched): {stroke * 1e3:.3f} ms "
          f"(normal closing {t_stroke:.1f} s)")
    print(format_window(pts))
    print("wall per trip [s]: " + " ".join(f"{w:.1f}" for w in walls)
          + f"   median {statistics.median(walls):.1f} s")
    print(f"every trip ends with the contacts open: {ok_open}")
    print(f"books closed to <= 1e-6 J in every trip: {ok_books} (largest "
          f"{max(p.result.closure_J for p in pts):.2e} J)")
    return 0 if ok_open and ok_books else 1


if __name__ == "__main__":
    raise SystemExit(main())
