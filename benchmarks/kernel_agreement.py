"""Record or compare the tabulated kernel's results on the reference breaker.

``python benchmarks/kernel_agreement.py record FILE`` stores the closing and opening
(coupled friction; plain, with reactions and with a trajectory record) of the
vacuum-breaker example; ``... compare FILE`` reruns them and prints the largest
relative difference of every quantity (event times, event states, final state, peak
kinetic energy, energy closure, peak loads, trajectory) — a check that a kernel change
kept the results.
"""

from __future__ import annotations

import pickle
import sys
from typing import Any

import numpy as np

from toggledyn.dynamics.engine import tables_for
from toggledyn.examples import example_path
from toggledyn.model.loader import load_model


def results() -> dict[str, Any]:
    """The runs' results as plain arrays, by operation and variant."""
    mech = load_model(example_path("vacuum-breaker"))
    out: dict[str, Any] = {}
    for op in ("close", "open"):
        tab = tables_for(mech, op, friction="coupled")
        p = tab.start(mech)._replace(rtol=1e-5, atol=1e-8)
        for variant, kw in (("plain", {}), ("reactions", {"reactions": True}),
                            ("record", {"record": 2000})):
            run = tab.run(p, **kw)
            d: dict[str, Any] = {
                "status": run.status, "steps": run.steps, "t": run.t_final,
                "y": np.array(run.y_final),
                "ev_kind": [e[0] for e in run.events], "ev_name": [e[1] for e in run.events],
                "ev_t": np.array([e[2] for e in run.events]),
                "ev_y": np.array([e[3] for e in run.events]),
                "ev_v": np.array([e[4] for e in run.events]),
            }
            for name in ("kinetic_max", "closure_max"):
                if hasattr(run, name):
                    d[name] = float(getattr(run, name))
            if kw.get("reactions"):
                d["loads"] = np.array(list(run.peak_loads.values())
                                      + list(run.latch_loads.values()))
            if kw.get("record"):
                d["traj"] = [np.array(a) for a in run.trajectory]
            out[f"{op}/{variant}"] = d
    return out


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape != b.shape:
        return float("inf")
    if a.size == 0:
        return 0.0
    scale = max(float(np.max(np.abs(b))), 1e-300)
    return float(np.max(np.abs(a - b))) / scale


def compare(ref: dict[str, Any], new: dict[str, Any]) -> float:
    """Print and return the largest relative difference over every quantity."""
    worst = 0.0
    for key, r in ref.items():
        n = new[key]
        same = (r["status"] == n["status"] and r["ev_kind"] == n["ev_kind"]
                and r["ev_name"] == n["ev_name"])
        diffs = {"steps": f"{r['steps']} -> {n['steps']}"}
        rels = {}
        for q in r:
            if q in ("status", "ev_kind", "ev_name", "steps"):
                continue
            if q == "traj":
                rels[q] = max(_rel(a, b) for a, b in zip(n[q], r[q], strict=True)) \
                    if all(a.shape == b.shape for a, b in zip(n[q], r[q], strict=True)) \
                    else float("inf")
            else:
                rels[q] = _rel(n[q], r[q])
        m = max(rels.values())
        worst = max(worst, m if same else float("inf"))
        print(f"{key:16s} same status/events: {same}  steps {diffs['steps']}  max rel {m:.3g}  "
              + " ".join(f"{q}={v:.2g}" for q, v in rels.items()))
    print(f"worst relative difference: {worst:.3g}")
    return worst


if __name__ == "__main__":
    mode, path = sys.argv[1], sys.argv[2]
    if mode == "record":
        with open(path, "wb") as fh:
            pickle.dump(results(), fh)
    else:
        with open(path, "rb") as fh:
            sys.exit(0 if compare(pickle.load(fh), results()) <= 1e-12 else 1)
