"""The breaker's O-C-O sequence on the compiled engine against the coupled engine.

Every step after the first starts where the previous one left; this checks that such a
step gives the coupled engine's numbers on the compiled engine, and times both.

    python benchmarks/sequence_engines.py [--sequence O-C-O]

Prints each engine's wall time, each step's engine and books, and the largest relative
difference of every breaker number between the two engines.
"""

from __future__ import annotations

import argparse
import time

import toggledyn as td
from toggledyn.breaker.sequence import run_sequence


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sequence", default="O-C-O")
    args = ap.parse_args()
    mech = td.load_model("vacuum-breaker")
    run_sequence(mech, "O")  # tables and compile outside the timing
    out = {}
    for engine in ("auto", "coupled"):
        t0 = time.perf_counter()
        out[engine] = run_sequence(mech, args.sequence, engine=engine)
        dt = time.perf_counter() - t0
        print(f"{engine}: {dt:.1f} s")
        for s in out[engine].steps:
            print(f"  {s.letter} {s.operation}: engine {s.result.settings.get('engine')}, "
                  f"books {s.breaker.closure_residual_rel:.2e}")
    diffs = []
    for a, b in zip(out["auto"].as_dict()["steps"], out["coupled"].as_dict()["steps"],
                    strict=True):
        for key, va in a.items():
            vb = b.get(key)
            if isinstance(va, float) and isinstance(vb, float) and key != "closure_residual_rel":
                diffs.append((abs(va - vb) / max(abs(vb), 1e-12), abs(va - vb),
                              f"{a['letter']} {key}"))
    diffs.sort(reverse=True)
    print("largest relative differences of the breaker numbers (relative, absolute):")
    for rel, ab, where in diffs[:6]:
        print(f"  {where}: {rel:.2e} ({ab:.3g})")

if __name__ == "__main__":
    main()
