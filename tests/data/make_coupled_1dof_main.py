"""Generate tests/data/coupled_1dof_main.npz (run once from main, commit 2db070e, before
the n-degree-of-freedom change of the coupled engine; the arrays are checked in)."""

import pathlib

import numpy as np

import toggledyn.examples as ex
from toggledyn.dynamics.coupled import CoupledSettings, simulate_coupled
from toggledyn.model.loader import load_model

ROOT = pathlib.Path(ex.__file__).parent
CASES = [("vacuum-breaker", "close", 0.018), ("vacuum-breaker", "open", 0.012),
         ("fourbar-toggle", None, None)]
ENERGY = ("energy.closure", "energy.friction", "energy.impact", "energy.total",
          "energy.contact")


def main() -> None:
    out = {}
    for model, op, tend in CASES:
        m = load_model(ROOT / f"{model}.toml")
        r = simulate_coupled(m, op, t_end=tend, settings=CoupledSettings(n_out=101))
        key = f"{model}_{op or m.operations[0].name}__"
        out[key + "t"] = r.t
        out[key + "theta"] = r.theta
        out[key + "omega"] = r.omega
        for c in ENERGY:
            out[key + c] = r.channels[c]
        for c in sorted(r.channels):
            if c.startswith("assembly.") and c.endswith((".theta", ".omega")):
                out[key + c] = r.channels[c]
        if r.output:
            out[key + r.output] = r.channels[r.output]
    np.savez_compressed(pathlib.Path(__file__).with_name("coupled_1dof_main.npz"), **out)


if __name__ == "__main__":
    main()
