"""Cost against size: simulation time of a chain of n four-bar loops, n = 1 … 8.

Run:  python benchmarks/bench_size.py [--max-loops 8] [--repeat 5] [--friction off]

Loop i is a crank-rocker four-bar on the ground pivots (i·100 mm, 0) and
((i+1)·100 mm, 0): input link 30 mm, coupler 90 mm, rocker 60 mm.  The rocker of loop
i carries, 30 mm from its pivot, the pin of loop i+1's coupler, so that the chain has
one degree of freedom, 2n + 1 moving bodies and 3n + 1 pin joints, driven from rest by
a tension spring on the first crank.  Every
position is solved by circle intersection here (an independent assembly) and written
into the model as the drawing pose.

Prints, per n: bodies, joints, the median wall time of ``toggledyn.simulate`` (the exact
single-assembly engine) over ``--repeat`` runs (after a warm-up), right-hand-side
evaluations, time per evaluation, and the growth exponent of the time per evaluation
between successive sizes (1 means linear in the number of loops); then the run as
``toggledyn run`` makes it on the compiled engine (fresh tables, kernel, exact
recording), its tables alone, and the growth exponent of the compiled run's time.  The
time is the whole call: compile the system, assemble, integrate and record every output
channel.  Timings are wall-clock on a
shared machine: compare the ratios of one run, not absolute numbers across machines.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from typing import Any

import numpy as np

import toggledyn as td

CRANK, COUPLER, ROCKER, PITCH = 0.030, 0.090, 0.060, 0.100
START = math.radians(120.0)


def _meet(p: np.ndarray, r1: float, q: np.ndarray, r2: float, upper: bool) -> np.ndarray:
    """The intersection of the circles (p, r1) and (q, r2) on the chosen side of pq."""
    d = float(np.hypot(*(q - p)))
    a = (r1 * r1 - r2 * r2 + d * d) / (2 * d)
    h = math.sqrt(max(r1 * r1 - a * a, 0.0))
    e = (q - p) / d
    base = p + a * e
    n = np.array([-e[1], e[0]])
    return base + (h if upper else -h) * n


def _mm(v: float) -> str:
    return f"{v * 1e3:.9f} mm"


def chain(n: int, friction: bool) -> dict[str, Any]:
    """The model dict of a chain of ``n`` four-bar loops (see the module docstring)."""
    ground = {f"P{i}": [_mm(i * PITCH), "0 mm"] for i in range(n + 1)}
    ground["S"] = [_mm(0.06), _mm(-0.05)]
    bodies: dict[str, Any] = {}
    joints: dict[str, Any] = {}
    mu = {"pin_radius": "2.5 mm", "mu": 0.1} if friction else {}
    # the first crank, at START
    tip = np.array([CRANK * math.cos(START), CRANK * math.sin(START)])
    bodies["crank0"] = {"mass": "60 g", "inertia": "6 kg*mm^2", "cg": ["15 mm", "0 mm"],
                        "points": {"P": ["0 mm", "0 mm"], "B": ["30 mm", "0 mm"]},
                        "pose": ["0 mm", "0 mm", f"{math.degrees(START):.9f} deg"]}
    joints["J0"] = {"type": "revolute", "a": "ground.P0", "b": "crank0.P", **mu}
    drive_from = "crank0.B"
    for i in range(n):
        pivot = np.array([(i + 1) * PITCH, 0.0])
        c = _meet(tip, COUPLER, pivot, ROCKER, upper=True)
        phi_c = math.atan2(*(c - tip)[::-1])
        bodies[f"coupler{i}"] = {
            "mass": "90 g", "inertia": "62 kg*mm^2", "cg": ["45 mm", "0 mm"],
            "points": {"B": ["0 mm", "0 mm"], "C": ["90 mm", "0 mm"]},
            "pose": [_mm(tip[0]), _mm(tip[1]), f"{math.degrees(phi_c):.9f} deg"]}
        phi_r = math.atan2(*(c - pivot)[::-1])
        # the next loop's pin: 30 mm from the pivot, 60 deg ahead of C on the rocker
        off = math.radians(60.0)
        nxt = pivot + CRANK * np.array([math.cos(phi_r + off), math.sin(phi_r + off)])
        bodies[f"rocker{i}"] = {
            "mass": "70 g", "inertia": "22 kg*mm^2", "cg": ["30 mm", "0 mm"],
            "points": {"D": ["0 mm", "0 mm"], "C": ["60 mm", "0 mm"],
                       "B": [_mm(CRANK * math.cos(off)), _mm(CRANK * math.sin(off))]},
            "pose": [_mm(pivot[0]), _mm(pivot[1]), f"{math.degrees(phi_r):.9f} deg"]}
        prev = "crank0" if i == 0 else f"rocker{i - 1}"
        joints[f"B{i}"] = {"type": "revolute", "a": f"{prev}.B", "b": f"coupler{i}.B", **mu}
        joints[f"C{i}"] = {"type": "revolute", "a": f"coupler{i}.C", "b": f"rocker{i}.C", **mu}
        joints[f"D{i}"] = {"type": "revolute", "a": f"ground.P{i + 1}", "b": f"rocker{i}.D",
                           **mu}
        tip = nxt
    return {
        "schema_version": 1, "name": f"fourbar-chain-{n}", "ground": ground,
        "bodies": bodies, "joints": joints,
        "springs": {"drive": {"a": "ground.S", "b": drive_from, "stiffness": "500 N/m",
                              "free_length": "40 mm", "mode": "tension"}},
        "operations": [{"name": "snap", "coordinate": "J0",
                        "theta0": f"{math.degrees(START):.9f} deg", "t_end": "20 ms",
                        "output": f"body.rocker{n - 1}.angle"}]}


def main() -> None:
    ap = argparse.ArgumentParser(description="simulation cost against the number of loops")
    ap.add_argument("--max-loops", type=int, default=8)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--friction", choices=("off", "coupled"), default="off")
    ap.add_argument("--rtol", type=float, default=1e-8)
    args = ap.parse_args()
    integ = td.Adaptive(rtol=args.rtol, atol=args.rtol * 1e-2)
    print(f"chain of n four-bar loops, friction {args.friction}, rtol {args.rtol:g}; "
          f"median of {args.repeat} runs")
    print(f"{'n':>2} {'bodies':>6} {'joints':>6} {'ms':>9} {'rhs evals':>9} "
          f"{'us/eval':>8} {'growth':>7} {'compiled ms':>11} {'tables ms':>9} {'growth':>7}")
    prev: tuple[int, float] | None = None
    prev_c: tuple[int, float] | None = None
    for n in range(1, args.max_loops + 1):
        mech = td.model_from_dict(chain(n, args.friction == "coupled"))
        res = td.simulate(mech, integrator=integ, friction=args.friction)  # warm-up
        ts = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            res = td.simulate(mech, integrator=integ, friction=args.friction)
            ts.append(time.perf_counter() - t0)
        med = statistics.median(ts)
        evals = int(res.settings.get("rhs_evaluations", 0)) or 1
        per = med / evals
        growth = (math.log(per / prev[1]) / math.log(n / prev[0])) if prev else math.nan
        comp, tab = _compiled(mech, args.rtol, args.friction, args.repeat)
        growth_c = (math.log(comp / prev_c[1]) / math.log(n / prev_c[0])) if prev_c \
            else math.nan
        print(f"{n:2d} {len(mech.bodies):6d} {len(mech.joints):6d} {med * 1e3:9.2f} "
              f"{evals:9d} {per * 1e6:8.1f} {growth:7.2f} {comp * 1e3:11.2f} "
              f"{tab * 1e3:9.2f} {growth_c:7.2f}")
        prev = (n, per)
        prev_c = (n, comp)


def _compiled(mech: td.Mechanism, rtol: float, friction: str, repeat: int
              ) -> tuple[float, float]:
    """Median wall time (s) of the run as ``toggledyn run`` makes it (the compiled
    engine: fresh tables of the exact kinematics, the kernel and its recording from
    the tables) and of building the tables alone."""
    from toggledyn.dynamics import engine
    from toggledyn.dynamics.coupled import CoupledSettings

    op = mech.operations[0]
    st = CoupledSettings.of_operation(op, rtol=rtol, atol=rtol * 1e-2, n_out=401)
    whole, tables = [], []
    for _ in range(repeat + 1):  # the first is a warm-up
        engine._TABLES.clear()
        t0 = time.perf_counter()
        engine.tables_for(mech, op.name, friction=friction)
        t1 = time.perf_counter()
        engine._TABLES.clear()
        res = engine.simulate_operation(mech, op, settings=st, friction=friction)
        t2 = time.perf_counter()
        assert res.settings["engine"] == "tabulated", res.settings.get("tabulated_refused")
        tables.append(t1 - t0)
        whole.append(t2 - t1)
    return statistics.median(whole[1:]), statistics.median(tables[1:])


if __name__ == "__main__":
    main()
