"""Random planar linkages with pin and guide friction: does a default run ever abort?

Run:  python benchmarks/random_friction_linkages.py [--n 200] [--seed 11] [--timeout 120]
      [--jobs 1] [--start 0] [--json out.json] [--jsonl progress.jsonl]

A seeded generator builds ``--n`` model dicts (the families take turns):

* ``crank-rocker`` — Grashof four-bars whose shortest link is the crank;
* ``fourbar-other`` — every other four-bar (Grashof double-crank / double-rocker and
  non-Grashof triple rockers), started inside the assemblable range;
* ``slider-crank`` — in-line or offset, the slider on a guide with a bearing length;
* ``knee-lever`` — equal-link knee-lever presses (upper link at the ground pin O, knee B,
  ram C on a guide through O) driven over centre onto a hard stop against a
  compression-only workpiece spring.

Every case is driven from rest by a torsion spring at the ground pin or by a linear
spring, with one random Coulomb coefficient μ (log-uniform in 0.001–0.3) on every
joint and random pin radii (1–6 mm).  The drawing poses are computed by circle
intersection on the chosen assembly branch, so the loader's assembly (a damped Newton
solve from the drawing position) starts on the solution.

Each case runs ``toggledyn.simulate(mech)`` at default settings in its own process
(fork) with a wall-clock ``--timeout`` and is classified: completed (its status, and
whether the energy books closed, ``closure_residual_rel < 1e-6``), aborted by a
``SimulationError`` (its message), any other exception (its traceback), or timeout.
Runs whose result reports ``rejected_trial_stages > 0`` are the runs in which a trial
stage of the stepper failed (friction with no consistent solution, no assembly, a
non-finite derivative) or lay too far beyond the solved branch
(:func:`toggledyn.dynamics.guards.check_reach`) — before commit 0546138 the first kind
aborted the run ("the mechanism self-locks" at a coordinate off the motion) and the
second walked the branch there anchor by anchor, for minutes.

The generator (:func:`make_case`) is also imported by
``tests/validation/test_trial_stages.py``: a case is fixed by ``(seed, index)``.

Timings are wall-clock on a shared machine (``--jobs`` processes at a time).
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import statistics
import sys
import time
import traceback
from dataclasses import dataclass, field
from typing import Any

import numpy as np

FAMILIES: tuple[str, ...] = ("crank-rocker", "fourbar-other", "slider-crank", "knee-lever")

#: books closed when the relative closure residual is below this
CLOSED_BOOKS = 1e-6


@dataclass(frozen=True)
class Case:
    """One generated linkage: its family, the ``(seed, index)`` that fixes it, a short
    description and the model dict for :func:`toggledyn.model_from_dict` (SI units)."""

    family: str
    seed: int
    index: int
    description: str
    model: dict[str, Any] = field(repr=False)


# ------------------------------------------------------------------ helpers
def _circle_intersection(p0: np.ndarray, r0: float, p1: np.ndarray, r1: float,
                         branch: int) -> np.ndarray | None:
    """Intersection of the circles (p0, r0) and (p1, r1) (m) on ``branch`` (+1: left of
    p0→p1, −1: right); None when they do not meet."""
    d_vec = p1 - p0
    d = float(np.hypot(*d_vec))
    if d == 0.0 or d > r0 + r1 or d < abs(r0 - r1):
        return None
    a = (r0 * r0 - r1 * r1 + d * d) / (2.0 * d)
    h = math.sqrt(max(r0 * r0 - a * a, 0.0))
    u = d_vec / d
    n = np.array([-u[1], u[0]])
    return p0 + a * u + branch * h * n


def _link(rng: np.random.Generator, length: float, name_a: str, name_b: str,
          origin: np.ndarray, angle: float) -> dict[str, Any]:
    """A uniform bar of ``length`` m from point ``name_a`` (frame origin) to ``name_b``
    (on the frame's x axis), drawn at ``origin`` (m) and ``angle`` (rad): mass from a
    random line density (0.5–2 kg/m), inertia about the CG m L²/12 (kg·m²)."""
    mass = float(rng.uniform(0.5, 2.0)) * length
    return {"mass": mass, "inertia": mass * length * length / 12.0,
            "cg": [0.5 * length, 0.0],
            "points": {name_a: [0.0, 0.0], name_b: [length, 0.0]},
            "pose": [float(origin[0]), float(origin[1]), float(angle)]}


def _mu(rng: np.random.Generator) -> float:
    """Coulomb coefficient, log-uniform in 0.001–0.3."""
    return float(math.exp(rng.uniform(math.log(1e-3), math.log(0.3))))


def _revolute(rng: np.random.Generator, a: str, b: str, mu: float) -> dict[str, Any]:
    return {"type": "revolute", "a": a, "b": b, "pin_radius": float(rng.uniform(1e-3, 6e-3)),
            "mu": mu}


def _rad(angle: float) -> str:
    """An angle (rad) written with its unit: a plain number beyond a full turn is refused
    as degrees without their unit (a drive's free angle may lie beyond one)."""
    return f"{angle!r} rad"


def _angle(v: np.ndarray) -> float:
    return float(math.atan2(v[1], v[0]))


def _torsion_drive(rng: np.random.Generator, joint: str, theta0: float) -> dict[str, Any]:
    """A torsion spring at ``joint`` (0.05–1 N·m/rad) unwound 60–240° either way."""
    swing = math.radians(float(rng.uniform(60.0, 240.0))) * float(rng.choice([-1.0, 1.0]))
    return {"joint": joint, "stiffness": float(rng.uniform(0.05, 1.0)),
            "free_angle": _rad(theta0 + swing)}


# ----------------------------------------------------------------- families
def _fourbar(rng: np.random.Generator, crank_rocker: bool) -> tuple[dict[str, Any], str]:
    d = float(rng.uniform(0.08, 0.12))
    for _ in range(10_000):
        if crank_rocker:
            a = float(rng.uniform(0.015, 0.04))
            b, c = (float(v) for v in rng.uniform(a + 0.01, 0.15, 2))
        else:
            a, b, c = (float(v) for v in rng.uniform(0.02, 0.15, 3))
        lengths = sorted((a, b, c, d))
        s, p, q, l_ = lengths
        grashof = s + l_ <= p + q
        is_cr = grashof and s == a and s + l_ <= p + q - 0.005
        if crank_rocker != is_cr:
            continue
        if not crank_rocker and grashof and s == a:
            continue  # a crank-rocker too close to its change point: not "other" either
        branch = int(rng.choice([-1, 1]))
        for _ in range(100):
            theta0 = float(rng.uniform(-math.pi, math.pi))
            A, D = np.zeros(2), np.array([d, 0.0])
            B = A + a * np.array([math.cos(theta0), math.sin(theta0)])
            r = float(np.hypot(*(D - B)))
            if not (abs(b - c) + 0.003 < r < b + c - 0.003):
                continue
            C = _circle_intersection(B, b, D, c, branch)
            if C is not None:
                break
        else:
            continue
        break
    else:  # pragma: no cover - the sampler always finds one
        raise RuntimeError("no four-bar found")
    mu = _mu(rng)
    kind = "crank-rocker" if crank_rocker else (
        "non-Grashof" if not grashof else
        "double-crank" if s == d else "double-rocker" if s == b else "Grashof rocker-crank")
    model: dict[str, Any] = {
        "schema_version": 1, "name": f"fourbar-{kind}",
        "ground": {"A": [0.0, 0.0], "D": [d, 0.0]},
        "bodies": {
            "crank": _link(rng, a, "A", "B", A, theta0),
            "coupler": _link(rng, b, "B", "C", B, _angle(C - B)),
            "rocker": _link(rng, c, "D", "C", D, _angle(C - D)),
        },
        "joints": {"A": _revolute(rng, "ground.A", "crank.A", mu),
                   "B": _revolute(rng, "crank.B", "coupler.B", mu),
                   "C": _revolute(rng, "coupler.C", "rocker.C", mu),
                   "D": _revolute(rng, "ground.D", "rocker.D", mu)},
        "operations": [{"name": "release", "coordinate": "A", "theta0": theta0,
                        "t_end": 0.1, "output": "body.rocker.angle"}],
    }
    if rng.random() < 0.5:
        model["torsion_springs"] = {"drive": _torsion_drive(rng, "A", theta0)}
        drive = "torsion spring at A"
    else:
        S = rng.uniform(-0.1, 0.15, 2)
        L0 = float(np.hypot(*(B - S)))
        model["ground"]["S"] = [float(S[0]), float(S[1])]
        model["springs"] = {"drive": {"a": "ground.S", "b": "crank.B",
                                      "stiffness": float(rng.uniform(200.0, 2000.0)),
                                      "free_length": L0 * float(rng.uniform(0.2, 0.8)),
                                      "mode": "tension"}}
        drive = "tension spring S-B"
    if rng.random() < 0.3:
        model["gravity"] = [0.0, -9.80665]
    desc = (f"{kind} a={a * 1e3:.1f} b={b * 1e3:.1f} c={c * 1e3:.1f} d={d * 1e3:.1f} mm, "
            f"branch {branch:+d}, theta0={math.degrees(theta0):.1f} deg, {drive}, mu={mu:.4g}")
    return model, desc


def _slider_crank(rng: np.random.Generator) -> tuple[dict[str, Any], str]:
    a = float(rng.uniform(0.02, 0.05))
    e = 0.0 if rng.random() < 0.5 else float(rng.uniform(-0.5, 0.5)) * a
    b = float(rng.uniform(2.0, 5.0)) * a
    branch = int(rng.choice([-1, 1]))  # slider to the right (+1) or left (−1) of O
    theta0 = float(rng.uniform(-math.pi, math.pi))
    B = a * np.array([math.cos(theta0), math.sin(theta0)])
    xc = float(B[0]) + branch * math.sqrt(b * b - (float(B[1]) - e) ** 2)
    C = np.array([xc, e])
    mu = _mu(rng)
    model: dict[str, Any] = {
        "schema_version": 1, "name": "slider-crank",
        "ground": {"O": [0.0, 0.0], "G": [0.0, e]},
        "bodies": {
            "crank": _link(rng, a, "O", "B", np.zeros(2), theta0),
            "rod": _link(rng, b, "B", "C", B, _angle(C - B)),
            "slider": {"mass": float(rng.uniform(0.05, 0.5)), "inertia": 1e-5,
                       "points": {"C": [0.0, 0.0]}, "pose": [xc, e, 0.0]},
        },
        "joints": {
            "O": _revolute(rng, "ground.O", "crank.O", mu),
            "B": _revolute(rng, "crank.B", "rod.B", mu),
            "C": _revolute(rng, "rod.C", "slider.C", mu),
            "guide": {"type": "prismatic", "guide": "ground.G", "slider": "slider.C",
                      "axis": [1, 0], "length": float(rng.uniform(0.01, 0.04)), "mu": mu},
        },
        "operations": [{"name": "release", "coordinate": "O", "theta0": theta0,
                        "t_end": 0.1, "output": "point.slider.C.x"}],
    }
    if rng.random() < 0.5:
        model["torsion_springs"] = {"drive": _torsion_drive(rng, "O", theta0)}
        drive = "torsion spring at O"
    else:
        # a spring along the guide from a ground point beyond the slider's travel
        W = np.array([branch * (a + b + 0.05), e])
        L0 = abs(float(W[0]) - xc)
        model["ground"]["W"] = [float(W[0]), float(W[1])]
        model["springs"] = {"drive": {"a": "ground.W", "b": "slider.C",
                                      "stiffness": float(rng.uniform(200.0, 2000.0)),
                                      "free_length": L0 * float(rng.uniform(0.2, 1.8)),
                                      "mode": "both"}}
        drive = "linear spring on the slider"
    desc = (f"crank {a * 1e3:.1f} rod {b * 1e3:.1f} offset {e * 1e3:.1f} mm, branch "
            f"{branch:+d}, theta0={math.degrees(theta0):.1f} deg, {drive}, mu={mu:.4g}")
    return model, desc


def knee_lever_model(*, length: float = 0.1, theta0_deg: float = -50.0,
                     stop_deg: float = -95.0, mu: float = 0.1, pin_radius: float = 0.005,
                     guide_length: float = 0.04, link_mass: float = 0.2,
                     ram_mass: float = 0.5, drive_stiffness: float = 2.0,
                     drive_free_deg: float = -200.0, work_stiffness: float = 5e4,
                     work_free: float = 0.103, restitution: float = 0.3,
                     rest_speed: float = 0.05, t_end: float = 0.5) -> dict[str, Any]:
    """An equal-link knee-lever press as a model dict (SI; angles given in degrees).

    The upper link (``length`` m) turns about the ground pin O; the lower link of the
    same length joins it at the knee B; the ram C slides on a vertical guide through O
    (bearing ``guide_length`` m).  A torsion spring at O (``drive_stiffness`` N·m/rad,
    free at ``drive_free_deg``) drives the knee from rest at ``theta0_deg`` through the
    dead centre (−90°, links in line, C at −2·length) onto a hard stop at ``stop_deg``;
    near the dead centre the ram compresses a workpiece spring (``work_stiffness`` N/m,
    compression only, ``work_free`` m long from W = (0, −3·length)).  Every joint has the
    Coulomb coefficient ``mu`` (pins of radius ``pin_radius`` m).
    """
    L = length
    phi = math.radians(theta0_deg)
    B = L * np.array([math.cos(phi), math.sin(phi)])
    C = np.array([0.0, 2.0 * L * math.sin(phi)])
    inertia = link_mass * L * L / 12.0
    return {
        "schema_version": 1, "name": "knee-lever-press",
        "description": "Equal-link knee-lever press driven over centre onto a stop",
        "ground": {"O": [0.0, 0.0], "G": [0.0, -L], "W": [0.0, -3.0 * L]},
        "bodies": {
            "upper": {"mass": link_mass, "inertia": inertia, "cg": [0.5 * L, 0.0],
                      "points": {"O": [0.0, 0.0], "B": [L, 0.0]}, "pose": [0.0, 0.0, phi]},
            "lower": {"mass": link_mass, "inertia": inertia, "cg": [0.5 * L, 0.0],
                      "points": {"B": [0.0, 0.0], "C": [L, 0.0]},
                      "pose": [float(B[0]), float(B[1]), _angle(C - B)]},
            "ram": {"mass": ram_mass, "inertia": 1e-5, "points": {"C": [0.0, 0.0]},
                    "pose": [0.0, float(C[1]), 0.0]},
        },
        "joints": {
            "O": {"type": "revolute", "a": "ground.O", "b": "upper.O",
                  "pin_radius": pin_radius, "mu": mu},
            "B": {"type": "revolute", "a": "upper.B", "b": "lower.B",
                  "pin_radius": pin_radius, "mu": mu},
            "C": {"type": "revolute", "a": "lower.C", "b": "ram.C",
                  "pin_radius": pin_radius, "mu": mu},
            "guide": {"type": "prismatic", "guide": "ground.G", "slider": "ram.C",
                      "axis": [0, 1], "length": guide_length, "mu": mu},
        },
        "torsion_springs": {"drive": {"joint": "O", "stiffness": drive_stiffness,
                                      "free_angle": math.radians(drive_free_deg)}},
        "springs": {"workpiece": {"a": "ground.W", "b": "ram.C", "stiffness": work_stiffness,
                                  "free_length": work_free, "mode": "compression"}},
        "operations": [{"name": "press", "coordinate": "O", "theta0": phi, "t_end": t_end,
                        "output": "point.ram.C.y"}],
        "hard_stops": {"over_centre": {"output": "joint.O.coordinate",
                                       "min": math.radians(stop_deg),
                                       "restitution": restitution, "rest_speed": rest_speed}},
    }


def _knee_lever(rng: np.random.Generator) -> tuple[dict[str, Any], str]:
    L = float(rng.uniform(0.06, 0.15))
    mu = _mu(rng)
    kw = {"length": L, "theta0_deg": float(rng.uniform(-70.0, -30.0)),
          "stop_deg": float(rng.uniform(-100.0, -91.0)), "mu": mu,
          "pin_radius": float(rng.uniform(1e-3, 6e-3)),
          "guide_length": float(rng.uniform(0.01, 0.05)),
          "link_mass": float(rng.uniform(0.1, 0.3)), "ram_mass": float(rng.uniform(0.2, 0.8)),
          "drive_stiffness": float(rng.uniform(0.5, 3.0)),
          "drive_free_deg": float(rng.uniform(-260.0, -160.0)),
          "work_stiffness": float(rng.uniform(1e4, 8e4)),
          "work_free": L * float(rng.uniform(1.01, 1.06)),
          "restitution": float(rng.uniform(0.2, 0.6))}
    model = knee_lever_model(**kw)
    # random pin radii per joint (the helper gives all the same one)
    for j in ("O", "B", "C"):
        model["joints"][j]["pin_radius"] = float(rng.uniform(1e-3, 6e-3))
    desc = (f"L={L * 1e3:.1f} mm, theta0={kw['theta0_deg']:.1f} deg, stop "
            f"{kw['stop_deg']:.1f} deg, k_drive={kw['drive_stiffness']:.2f} N*m/rad, "
            f"mu={mu:.4g}")
    return model, desc


def make_case(seed: int, index: int) -> Case:
    """The ``index``-th case of the sample ``seed``; the family is
    ``FAMILIES[index % 4]``, the parameters come from ``numpy.random.default_rng``
    seeded with ``(seed, index)`` (so a case does not depend on the sample size)."""
    family = FAMILIES[index % len(FAMILIES)]
    rng = np.random.default_rng([seed, index])
    if family == "crank-rocker":
        model, desc = _fourbar(rng, True)
    elif family == "fourbar-other":
        model, desc = _fourbar(rng, False)
    elif family == "slider-crank":
        model, desc = _slider_crank(rng)
    else:
        model, desc = _knee_lever(rng)
    model["name"] = f"{model['name']}-s{seed}-i{index}"
    return Case(family, seed, index, desc, model)


# -------------------------------------------------------------------- runs
def run_case(case: Case) -> dict[str, Any]:
    """Simulate one case at default settings and classify the outcome (no timeout)."""
    import toggledyn as td

    out: dict[str, Any] = {"family": case.family, "seed": case.seed, "index": case.index,
                           "description": case.description}
    try:
        mech = td.model_from_dict(case.model)
    except Exception:
        out.update(outcome="exception", detail="model: " + traceback.format_exc(), time_s=0.0)
        return out
    t0 = time.perf_counter()
    try:
        res = td.simulate(mech)
    except td.SimulationError as exc:
        out.update(outcome="aborted", detail=f"{type(exc).__name__}: {exc}",
                   time_s=time.perf_counter() - t0)
        return out
    except Exception:
        out.update(outcome="exception", detail=traceback.format_exc(),
                   time_s=time.perf_counter() - t0)
        return out
    out.update(outcome="completed", time_s=time.perf_counter() - t0, status=res.status,
               closure_residual_rel=res.closure_residual_rel,
               closed=bool(res.closure_residual_rel < CLOSED_BOOKS),
               rhs_evaluations=res.settings.get("rhs_evaluations"),
               rejected_trial_stages=res.settings.get("rejected_trial_stages"),
               detail=res.message)
    return out


def _worker(case: Case, conn: Any) -> None:
    try:
        conn.send(run_case(case))
    finally:
        conn.close()


def run_all(cases: list[Case], timeout: float, jobs: int, progress: bool = True,
            jsonl: str | None = None) -> list[dict[str, Any]]:
    """Run every case in its own forked process, at most ``jobs`` at a time, each killed
    after ``timeout`` s of wall time (outcome ``timeout``); ``jsonl``: append each
    outcome to this file as one JSON line as soon as it is known."""
    ctx = mp.get_context("fork")
    pending = list(cases)
    running: list[tuple[Case, Any, Any, float]] = []
    results: dict[tuple[int, int], dict[str, Any]] = {}
    done = 0
    while pending or running:
        while pending and len(running) < jobs:
            case = pending.pop(0)
            rx, tx = ctx.Pipe(duplex=False)
            p = ctx.Process(target=_worker, args=(case, tx), daemon=True)
            p.start()
            tx.close()
            running.append((case, p, rx, time.perf_counter()))
        still = []
        for case, p, rx, t0 in running:
            key = (case.seed, case.index)
            if rx.poll(0.02):
                try:
                    results[key] = rx.recv()
                except EOFError:
                    results[key] = {"family": case.family, "seed": case.seed,
                                    "index": case.index, "description": case.description,
                                    "outcome": "exception", "time_s": 0.0,
                                    "detail": f"worker died (exit code {p.exitcode})"}
                p.join()
            elif time.perf_counter() - t0 > timeout:
                p.terminate()
                p.join()
                results[key] = {"family": case.family, "seed": case.seed, "index": case.index,
                                "description": case.description, "outcome": "timeout",
                                "time_s": timeout, "detail": f"killed after {timeout:g} s"}
            elif not p.is_alive() and not rx.poll(0):
                results[key] = {"family": case.family, "seed": case.seed, "index": case.index,
                                "description": case.description, "outcome": "exception",
                                "time_s": 0.0,
                                "detail": f"worker died (exit code {p.exitcode})"}
            else:
                still.append((case, p, rx, t0))
                continue
            rx.close()
            done += 1
            if jsonl:
                with open(jsonl, "a", encoding="utf-8") as fh:
                    fh.write(json.dumps(results[key]) + "\n")
            if progress:
                r = results[key]
                print(f"  [{done}/{len(cases)}] {case.family} i={case.index}: {r['outcome']}"
                      f" {r.get('status', '')} {r['time_s']:.2f} s rejected "
                      f"{r.get('rejected_trial_stages')}", file=sys.stderr)
        running = still
    return [results[(c.seed, c.index)] for c in cases]


def table(results: list[dict[str, Any]]) -> str:
    """Per-family counts: completed (of which books closed), aborted, other exceptions,
    timeouts, runs with rejected trial stages, median wall time per run (s)."""
    head = (f"{'family':<14} {'n':>4} {'completed':>9} {'closed':>6} {'aborted':>7} "
            f"{'traceback':>9} {'timeout':>7} {'rejected>0':>10} {'median s':>8}  statuses")
    lines = [head, "-" * len(head)]
    for fam in (*FAMILIES, "all"):
        rs = [r for r in results if fam in ("all", r["family"])]
        if not rs:
            continue
        comp = [r for r in rs if r["outcome"] == "completed"]
        statuses: dict[str, int] = {}
        for r in comp:
            statuses[r["status"]] = statuses.get(r["status"], 0) + 1
        rej = sum(1 for r in comp if (r.get("rejected_trial_stages") or 0) > 0)
        rej_s = str(rej) if any(r.get("rejected_trial_stages") is not None for r in comp) \
            else "n/a"
        med = statistics.median(r["time_s"] for r in rs)
        lines.append(
            f"{fam:<14} {len(rs):>4} {len(comp):>9} {sum(r['closed'] for r in comp):>6} "
            f"{sum(r['outcome'] == 'aborted' for r in rs):>7} "
            f"{sum(r['outcome'] == 'exception' for r in rs):>9} "
            f"{sum(r['outcome'] == 'timeout' for r in rs):>7} {rej_s:>10} {med:>8.2f}  "
            + ", ".join(f"{k} {v}" for k, v in sorted(statuses.items())))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=200, help="number of cases (default 200)")
    ap.add_argument("--seed", type=int, default=11, help="sample seed (default 11)")
    ap.add_argument("--start", type=int, default=0, help="first case index (default 0)")
    ap.add_argument("--timeout", type=float, default=120.0, help="per-case wall limit, s")
    ap.add_argument("--jobs", type=int, default=1, help="processes at a time (default 1)")
    ap.add_argument("--json", help="write every case's outcome to this file")
    ap.add_argument("--jsonl", help="append each outcome to this file as it completes")
    ap.add_argument("--quiet", action="store_true", help="no per-case progress lines")
    args = ap.parse_args(argv)
    if args.n < 1 or args.jobs < 1 or args.start < 0 or not args.timeout > 0:
        ap.error("--n and --jobs must be >= 1, --start >= 0 and --timeout > 0")
    import toggledyn

    print(f"toggledyn from {toggledyn.__file__}; seed {args.seed}, n {args.n}, "
          f"timeout {args.timeout:g} s, jobs {args.jobs}")
    cases = [make_case(args.seed, i) for i in range(args.start, args.start + args.n)]
    t0 = time.perf_counter()
    results = run_all(cases, args.timeout, args.jobs, progress=not args.quiet,
                      jsonl=args.jsonl)
    print(f"wall {time.perf_counter() - t0:.1f} s")
    print(table(results))
    bad = [r for r in results if r["outcome"] != "completed" or not r["closed"]]
    for r in bad:
        detail = r["detail"].strip().splitlines()
        print(f"\n{r['family']} seed {r['seed']} index {r['index']} ({r['description']}): "
              f"{r['outcome']} {r.get('status', '')} "
              f"closure {r.get('closure_residual_rel', float('nan')):.3g}\n    "
              + "\n    ".join(detail[-6:]))
    rej = [r for r in results if (r.get("rejected_trial_stages") or 0) > 0]
    if rej:
        print("\nruns with rejected trial stages (seed, index, family, count): "
              + "; ".join(f"{r['seed']},{r['index']},{r['family']},{r['rejected_trial_stages']}"
                          for r in rej))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(results, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
