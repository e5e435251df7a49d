"""Generate tests/data/coupled_1dof_main.npz from main (commit 2db070e) before the n-DOF change."""
import time, numpy as np
from toggledyn.model.loader import load_model
from toggledyn.dynamics.coupled import simulate_coupled, CoupledSettings
import toggledyn.examples as ex, pathlib
root = pathlib.Path(ex.__file__).parent
out = {}
for model, op, tend in [("vacuum-breaker", "close", 0.02), ("vacuum-breaker", "open", 0.012), ("fourbar-toggle", None, None)]:
    m = load_model(root / f"{model}.toml")
    t0 = time.perf_counter()
    r = simulate_coupled(m, op, t_end=tend, settings=CoupledSettings(n_out=101))
    print(model, op, time.perf_counter()-t0, r.status, len(r.t), r.channels["energy.closure"][-1], [e.kind for e in r.events][:20])
    key = f"{model}_{op or m.operations[0].name}"
    out[key + "__t"] = r.t; out[key+"__theta"] = r.theta; out[key+"__omega"] = r.omega
    for c in ("energy.closure", "energy.friction", "energy.impact", "energy.total", "energy.contact"):
        out[key+"__"+c] = r.channels[c]
    for c in sorted(r.channels):
        if c.startswith("assembly.") and (c.endswith(".theta") or c.endswith(".omega")):
            out[key+"__"+c] = r.channels[c]
    if r.output: out[key+"__"+r.output] = r.channels[r.output]
np.savez_compressed(str(pathlib.Path(__file__).with_name("coupled_1dof_main.npz")), **out)
print(len(out))
