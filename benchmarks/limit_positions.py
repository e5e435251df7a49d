"""Random linkages driven through the limit positions of their driving coordinate.

Crank-rocker four-bars driven from the rocker joint and slider-cranks driven from the
slider, each with enough kinetic energy for the crank to turn one and a half times — so
the driving coordinate reaches the end of its range at least twice (the rocker's two
limit positions; the slider's two dead centres).  Every linkage runs twice with the
same start: driven from the rocker / slider (the coordinate reaches its limits) and
driven from the crank (no limit position); the reference for both is the quadrature of
``benchmarks/linkage_references.py`` (numpy/scipy only).

Printed per family and overall: runs, runs that hang (the guard's wall-time limit,
``--max-wall`` s), false lock-ups (status or event ``lockup``), other failures, the
median and largest ratio of the wall time of the limit-position run to the run without
one, the median and largest crank-angle error against the reference at the end, the
median number of coordinate switches, and the largest energy-book residual of both
runs.  Wall times are single runs; a pair whose limit-position run took more than
twice the other is timed again, and the median of three runs of each is used::

    python benchmarks/limit_positions.py [--n 220] [--seed 1] [--rtol 1e-9] [--json]

Lengths of a few centimetres to a decimetre, masses of grams to a hundred grams.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time
from typing import Any

import linkage_references  # the sibling script (benchmarks/ is on sys.path)
import numpy as np


def make_case(rng: np.random.Generator, family: str) -> dict[str, Any]:
    """A random linkage of ``family`` (``"four-bar"`` or ``"slider-crank"``), its start
    and the reference: a dict with the linkage, θ₀ (deg), crank rate, t_end and the
    driving rate of the limit-position coordinate."""
    R = linkage_references
    scale = float(rng.uniform(0.02, 0.1))
    for _ in range(1000):
        m = tuple(float(v) for v in rng.uniform(0.002, 0.1, 3))
        if family == "four-bar":
            a = float(rng.uniform(0.2, 0.4)) * scale
            b, c, d = (float(v) * scale for v in rng.uniform(0.5, 1.5, 3))
            s_, p, q, l_ = sorted((a, b, c, d))
            if s_ != a or s_ + l_ > p + q - 0.05 * scale:
                continue  # a crank-rocker clear of its change point
            L = (a, b, c)
            inert = tuple(mi * li * li / 12.0 for mi, li in zip(m, L, strict=True))
            link = R.FourBar(masses=m, inertias=inert, k=float(rng.uniform(1.0, 200.0)),
                             L0=float(rng.uniform(0.0, 0.5)) * scale,
                             W=(float(rng.uniform(-1, 1)) * scale,
                                float(rng.uniform(-1, 1)) * scale),
                             a=a, b=b, c=c, d=d, branch=int(rng.choice([-1, 1])))
        else:
            r = float(rng.uniform(0.2, 0.45)) * scale
            l_ = float(rng.uniform(1.5, 4.0)) * r
            inert = (m[0] * r * r / 12.0, m[1] * l_ * l_ / 12.0, m[2] * 1e-4 * scale)
            link = R.SliderCrank(masses=m, inertias=inert, k=float(rng.uniform(1.0, 200.0)),
                                 L0=float(rng.uniform(0.0, 0.5)) * scale,
                                 W=(-float(rng.uniform(0.5, 2.0)) * scale, 0.0), r=r, l=l_,
                                 c1=0.5 * r, c2=float(rng.uniform(0.2, 0.8)) * l_)
        th0 = float(rng.uniform(0.0, 360.0))
        phis = np.linspace(0.0, 2 * math.pi, 721)
        vmax = max(link.V(p) for p in phis)
        I0, _ = link.I_dI(math.radians(th0))
        # kinetic energy 0.5–3 × the spring's largest potential rise
        rise = vmax - link.V(math.radians(th0))
        ek = float(rng.uniform(0.5, 3.0)) * max(rise, 1e-3 * vmax, 1e-6) + max(rise, 0.0)
        w0 = float(rng.choice([-1.0, 1.0])) * math.sqrt(2.0 * ek / I0)
        ref = R.Reference(link, math.radians(th0), w0)
        t_end = ref.time_at(math.radians(th0) + math.copysign(3 * math.pi, w0))
        bodies, (_P, _P1) = link.kin(math.radians(th0))
        rate = (bodies[2][4] if family == "four-bar" else float(bodies[2][1][0])) * w0
        return {"family": family, "link": link, "ref": ref, "theta0_deg": th0,
                "w0": w0, "t_end": t_end, "rate": rate}
    raise RuntimeError("no linkage found")  # pragma: no cover


def run_case(case: dict[str, Any], rtol: float, max_wall: float) -> dict[str, Any]:
    """Both runs of a case: outcome, wall times, crank-angle errors, switches, books."""
    import toggledyn as td
    from toggledyn.dynamics.guards import Limits
    from toggledyn.model.loader import model_from_dict

    fam = case["family"]
    link, ref = case["link"], case["ref"]
    limit_coord, crank_coord = ("O4", "O2") if fam == "four-bar" else ("guide", "O")
    out: dict[str, Any] = {"family": fam}
    for tag, coord, rate in (("limit", limit_coord, case["rate"]),
                             ("regular", crank_coord, case["w0"])):
        mech = model_from_dict(link.model(case["theta0_deg"], rate, case["t_end"],
                                          coordinate=coord))
        t0 = time.perf_counter()
        try:
            res = td.simulate(mech, rtol=rtol, atol=rtol * 1e-3, friction="off", stops=(),
                              t_out=np.linspace(0.0, case["t_end"], 5),
                              limits=Limits(max_wall_s=max_wall))
        except td.GuardError as exc:
            out[tag] = {"outcome": "hang", "message": str(exc)[:200],
                        "wall_s": time.perf_counter() - t0}
            continue
        except Exception as exc:
            out[tag] = {"outcome": "error", "message": f"{type(exc).__name__}: {exc}"[:300],
                        "wall_s": time.perf_counter() - t0}
            continue
        wall = time.perf_counter() - t0
        crank = res.channels["body.crank.angle"]
        err = max(abs(ref.angle_error(t, c)) for t, c in zip(res.t[1:], crank[1:],
                                                              strict=True))
        lock = res.status == "lockup" or any(e.kind == "lockup" for e in res.events)
        out[tag] = {"outcome": "lockup" if lock else ("ok" if res.status == "t_end"
                                                      else res.status),
                    "wall_s": wall, "error_rad": err,
                    "switches": sum(e.kind == "switch" for e in res.events),
                    "books": res.closure_residual_rel}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=220, help="linkages (half of each family)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--rtol", type=float, default=1e-9)
    ap.add_argument("--max-wall", type=float, default=30.0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    rows = []
    for i in range(args.n):
        fam = "four-bar" if i % 2 == 0 else "slider-crank"
        case = make_case(rng, fam)
        row = run_case(case, args.rtol, args.max_wall)
        lim, reg = row["limit"], row["regular"]
        if (lim["outcome"] == reg["outcome"] == "ok"
                and lim["wall_s"] > 2.0 * reg["wall_s"]):
            # a slow-looking pair is timed again: the median of three runs of each
            reps = [run_case(case, args.rtol, args.max_wall) for _ in range(2)]
            for tag in ("limit", "regular"):
                row[tag]["wall_s"] = statistics.median(
                    [row[tag]["wall_s"]] + [r[tag]["wall_s"] for r in reps])
            row["retimed"] = True
        rows.append(row)
    summary: dict[str, Any] = {}
    for fam in ("four-bar", "slider-crank", "all"):
        sel = [r for r in rows if fam in ("all", r["family"])]
        lim = [r["limit"] for r in sel]
        good = [r for r in sel if r["limit"]["outcome"] == "ok"
                and r["regular"]["outcome"] == "ok"]
        ratios = [r["limit"]["wall_s"] / r["regular"]["wall_s"] for r in good]
        summary[fam] = {
            "runs": len(sel),
            "hang": sum(x["outcome"] == "hang" for x in lim),
            "false_lockup": sum(x["outcome"] == "lockup" for x in lim),
            "other_failures": sum(x["outcome"] not in ("ok", "hang", "lockup") for x in lim),
            "regular_failures": sum(r["regular"]["outcome"] != "ok" for r in sel),
            "time_ratio_median": statistics.median(ratios) if ratios else None,
            "time_ratio_max": max(ratios) if ratios else None,
            "time_ratio_over_3": sum(x > 3.0 for x in ratios),
            "limit_wall_median_s": statistics.median(x["wall_s"] for x in lim),
            "limit_wall_max_s": max(x["wall_s"] for x in lim),
            "error_median_rad": statistics.median(r["limit"]["error_rad"] for r in good),
            "error_max_rad": max(r["limit"]["error_rad"] for r in good),
            "regular_error_max_rad": max(r["regular"]["error_rad"] for r in good),
            "switches_median": statistics.median(r["limit"]["switches"] for r in good),
            "books_max": max(r["limit"]["books"] for r in good),
            "regular_books_max": max(r["regular"]["books"] for r in good),
            "retimed": sum(bool(r.get("retimed")) for r in sel),
        }
    failures = [r for r in rows if r["limit"]["outcome"] != "ok"]
    if args.json:
        print(json.dumps({"rtol": args.rtol, "summary": summary,
                          "failures": [dict(r.items()) for r in failures]},
                         indent=1, default=str))
        return 0
    print(f"rtol {args.rtol:g}, seed {args.seed}")
    for fam, s in summary.items():
        print(f"{fam:<13} runs {s['runs']}, hang {s['hang']}, false lock-up "
              f"{s['false_lockup']}, other failures {s['other_failures']} (crank-driven "
              f"failures {s['regular_failures']}); time limit/regular median "
              f"{s['time_ratio_median']:.2f}, max {s['time_ratio_max']:.2f} (over 3: "
              f"{s['time_ratio_over_3']}); wall median "
              f"{s['limit_wall_median_s']:.3f} s, max {s['limit_wall_max_s']:.3f} s; "
              f"crank error median {s['error_median_rad']:.1e}, max {s['error_max_rad']:.1e}"
              f" rad (crank-driven max {s['regular_error_max_rad']:.1e}); switches median "
              f"{s['switches_median']}; books max {s['books_max']:.1e} (crank-driven "
              f"{s['regular_books_max']:.1e}); pairs timed again (median of 3) "
              f"{s['retimed']}")
    for r in failures[:20]:
        print("failure:", r["family"], r["limit"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
