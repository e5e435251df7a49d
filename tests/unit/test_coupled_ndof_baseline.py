"""The n-degree-of-freedom generalization of the coupled engine leaves one-DOF
assemblies bit-for-bit as they were.

No independent route exists for "the same numbers as before", so the reference arrays
(tests/data/coupled_1dof_main.npz) were computed from main (commit 2db070e) BEFORE the
n-DOF change, by tests/data/make_coupled_1dof_main.py, and checked in; the runs here go
through the generalized engine (coordinate slots, the same event loop and recording)
and must reproduce them exactly.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import toggledyn.examples as examples
from toggledyn.dynamics.coupled import CoupledSettings, simulate_coupled
from toggledyn.model.loader import load_model

DATA = np.load(Path(__file__).parents[1] / "data" / "coupled_1dof_main.npz")
ROOT = Path(examples.__file__).parent


@pytest.mark.parametrize(("model", "op", "t_end"), [
    ("vacuum-breaker", "close", 0.018), ("vacuum-breaker", "open", 0.012),
    ("fourbar-toggle", None, None)])
def test_one_dof_assemblies_bit_for_bit(model: str, op: str | None, t_end: float | None) -> None:
    m = load_model(ROOT / f"{model}.toml")
    r = simulate_coupled(m, op, t_end=t_end, settings=CoupledSettings(n_out=101))
    key = f"{model}_{op or m.operations[0].name}__"
    names = [k[len(key):] for k in DATA.files if k.startswith(key)]
    assert "t" in names
    assert "energy.closure" in names
    got = {"t": r.t, "theta": r.theta, "omega": r.omega, **r.channels}
    for name in names:
        np.testing.assert_array_equal(got[name], DATA[key + name], err_msg=name)
    assert r.settings["degrees_of_freedom"] == dict.fromkeys(r.settings["assemblies"], 1)
