"""Full-revolution (periodic) tables: which random linkages run compiled, and how fast.

Run:  python benchmarks/periodic_tables.py [--n 24] [--seed 5] [--repeats 5]

1. Over the seeded random linkages of ``random_friction_linkages.make_case(seed, i)``
   (pin friction, torsion or linear spring drives), each case runs
   ``toggledyn.simulate(mech, engine="auto")`` once and its ``settings`` say what ran:
   a run whose ordinary tables (±90° about the start) were left ends either on the
   periodic tables of one turn (``settings["retry"]``, ``settings["tables"] ==
   "periodic"``) or on the exact engine (``settings["fallback"]``).  Printed: how many
   left the ordinary tables ("range" before this change: each of them took the exact
   engine), and how many of those still take the exact engine after it.
2. For every case that now runs on periodic tables: the wall time of one compiled
   run (``engine="auto"``, the tables cached as a command's are; median of
   ``--repeats``) against the exact engine's (``engine="exact"``; median of
   ``max(1, repeats // 2)``), and the largest difference of θ between the two relative
   to θ's range at the runs' events (friction stalls and reversals, the end: both
   engines land on them; their samples lie at different times; every sample where
   they share them), and the largest
   difference of the event times.  Also the crank-rocker of :func:`turning_fourbar`
   (4–4.6 turns), frictionless and with pin friction.
3. The cost of building periodic tables up front: the table build of each bundled
   example's operations, ordinary and periodic (``periodic=True``, one full turn
   tried for every revolute drive), median of ``--repeats`` (ms CPU).  The engine
   builds periodic ones only when a run leaves the ordinary tables.

Timings are on a shared machine: wall time for the runs, CPU time for the builds.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from random_friction_linkages import make_case

import toggledyn as td
from toggledyn.dynamics.engine import PERIODIC_SPAN, build_tables
from toggledyn.dynamics.tabulated import TabulatedOperation
from toggledyn.errors import ToggledynError
from toggledyn.examples import example_path
from toggledyn.model.elements import Mechanism
from toggledyn.model.loader import load_model

TH0 = 1.0  # the crank's start angle (rad)
STIFFNESS, PRELOAD = 0.005, 1.0  # the torsion spring at A: N·m/rad, N·m at the start


def _link(length: float, a: str, b: str, origin: np.ndarray, angle: float,
          density: float) -> dict:
    """A uniform bar of ``length`` m and line density ``density`` kg/m from point ``a``
    (frame origin) to ``b``, drawn at ``origin`` (m) and ``angle`` (rad)."""
    mass = density * length
    return {"mass": mass, "inertia": mass * length * length / 12.0,
            "cg": [0.5 * length, 0.0], "points": {a: [0.0, 0.0], b: [length, 0.0]},
            "pose": [float(origin[0]), float(origin[1]), float(angle)]}


def turning_fourbar(lengths: tuple[float, float, float, float] = (0.03, 0.10, 0.08, 0.10),
                    *, mu: float = 0.0, coordinate: str = "A", t_end: float = 0.075,
                    theta0: float = TH0) -> Mechanism:
    """A four-bar A-B-C-D (crank AB, coupler BC, rocker DC, ground AD along x; lengths
    in m, the crank twice as dense as the others), a torsion spring at the joint
    ``coordinate`` preloaded to PRELOAD, pin friction ``mu`` on every joint; drawn with
    the crank at ``theta0`` (rad) on the upper branch.  By default a Grashof
    crank-rocker whose crank turns 4–4.6 times in ``t_end`` (s) (shared with
    ``tests/validation/test_periodic_tables.py``)."""
    a, b, c, d = lengths
    A, D = np.zeros(2), np.array([d, 0.0])
    B = a * np.array([math.cos(theta0), math.sin(theta0)])
    v = D - B
    r = float(np.hypot(*v))
    along = (b * b - c * c + r * r) / (2.0 * r)
    C = B + along * v / r + math.sqrt(b * b - along * along) * np.array([-v[1], v[0]]) / r

    def ang(u: np.ndarray) -> float:
        return math.atan2(u[1], u[0])

    def rev(x: str, y: str) -> dict:
        return {"type": "revolute", "a": x, "b": y, "pin_radius": 0.004, "mu": mu}

    driven = {"A": (ang(B - A)), "D": ang(C - D)}[coordinate]
    return td.model_from_dict({
        "schema_version": 1, "name": "turning-fourbar",
        "ground": {"A": [0.0, 0.0], "D": [d, 0.0]},
        "bodies": {"crank": _link(a, "A", "B", A, ang(B - A), 2.0),
                   "coupler": _link(b, "B", "C", B, ang(C - B), 1.0),
                   "rocker": _link(c, "D", "C", D, ang(C - D), 1.0)},
        "joints": {"A": rev("ground.A", "crank.A"), "B": rev("crank.B", "coupler.B"),
                   "C": rev("coupler.C", "rocker.C"), "D": rev("ground.D", "rocker.D")},
        "torsion_springs": {"drive": {"joint": coordinate, "stiffness": STIFFNESS,
                                      "preload": PRELOAD}},
        "operations": [{"name": "run", "coordinate": coordinate, "theta0": driven,
                        "t_end": t_end, "output": "point.coupler.C.y"}]})


EXAMPLES = ("fourbar-toggle", "slider-crank-toggle", "toggle-clamp", "vacuum-breaker")


def _median_wall(fn: Callable[[], object], repeats: int) -> float:
    """The median wall time (s) of ``repeats`` calls of ``fn``."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def campaign(seed: int, n: int, repeats: int) -> None:
    """Parts 1 and 2 of the module docstring."""
    left = still_exact = 0
    rows = []
    for i in range(n):
        case = make_case(seed, i)
        mech = td.model_from_dict(case.model)
        try:
            res = td.simulate(mech, engine="auto")
        except ToggledynError as exc:
            print(f"{i:3d} {case.family:14s} error: {exc}")
            continue
        s = res.settings
        retried = "retry" in s
        fell = "range" in s.get("fallback", "")
        left += retried or fell
        still_exact += fell
        label = ("periodic" if retried else
                 "exact (fallback: " + s["fallback"].split(";")[0] + ")" if "fallback" in s
                 else s.get("engine", "?"))
        print(f"{i:3d} {case.family:14s} {label}", flush=True)
        if retried:
            rows.append((f"{i:4d} {case.family:14s}", mech, res))
    for mu in (0.0, 0.05):  # the tests' crank-rocker: 4–4.6 turns
        mech = turning_fourbar(mu=mu)
        rows.append((f"{'':4s} {'turning mu=' + str(mu):14s}", mech,
                     td.simulate(mech, engine="auto")))
    print(f"\nseed {seed}, {n} cases: {left} left the ordinary tables (all took the exact "
          f"engine before); after: {left - still_exact} ran on periodic tables, "
          f"{still_exact} still took the exact engine")
    print(f"\n{'case':>4s} {'family':14s} {'turns':>6s} {'compiled ms':>12s} "
          f"{'exact ms':>10s} {'ratio':>7s} {'max|dθ|/range':>14s} {'max|dt| s':>10s}")
    for label, mech, res in rows:
        t_fast = _median_wall(lambda m=mech: td.simulate(m, engine="auto"), repeats)
        ex = td.simulate(mech, engine="exact")
        t_ex = _median_wall(lambda m=mech: td.simulate(m, engine="exact"),
                            max(1, repeats // 2))
        span = float(np.ptp(ex.theta)) or 1.0
        # the two runs sample at different times (their events'); both land their events
        # (stalls, reversals, the end) exactly: θ compared there, event by event
        pairs = list(zip(res.events, ex.events, strict=False))
        d = max(abs(x.theta - y.theta) for x, y in pairs) / span
        dt = max(abs(x.t - y.t) for x, y in pairs)
        if np.array_equal(res.t, ex.t):  # no events: the same samples, compared all
            d = max(d, float(np.max(np.abs(res.theta - ex.theta))) / span)
        turns = span / (2 * np.pi)
        print(f"{label} {turns:6.2f} {1e3 * t_fast:12.2f} "
              f"{1e3 * t_ex:10.1f} {t_ex / t_fast:7.0f} {d:14.2e} {dt:10.1e}", flush=True)


def _build_cpu(mech: Mechanism, op: str, repeats: int,
               periodic: bool) -> tuple[float, TabulatedOperation]:
    """The median CPU time (ms) of building the tables of ``op`` (ordinary, or with
    ``periodic`` one turn tried for every revolute drive) and the last tables."""
    times = []
    for _ in range(repeats):
        t0 = time.process_time()
        tab = build_tables(mech, op, span=PERIODIC_SPAN if periodic else 1.0,
                           periodic=periodic)
        times.append(time.process_time() - t0)
    return 1e3 * statistics.median(times), tab


def build_costs(repeats: int) -> None:
    """Part 3 of the module docstring."""
    print(f"\n{'example / operation':34s} {'ordinary ms':>12s} {'periodic ms':>12s} "
          "periodic assemblies")
    for name in EXAMPLES:
        mech = load_model(example_path(name))
        for op in mech.operations:
            try:
                t_ord, _ = _build_cpu(mech, op.name, repeats, False)
                t_per, tab = _build_cpu(mech, op.name, repeats, True)
            except ToggledynError as exc:
                print(f"{name + ' / ' + op.name:34s} not tabulated: {exc}")
                continue
            per = [c for c, p in zip(tab.assemblies, tab.periodic, strict=True) if p]
            print(f"{name + ' / ' + op.name:34s} {t_ord:12.1f} {t_per:12.1f} "
                  f"{', '.join(per) or '-'}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=24)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    campaign(a.seed, a.n, a.repeats)
    build_costs(a.repeats)


if __name__ == "__main__":
    main()
