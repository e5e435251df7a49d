"""The n-degree-of-freedom generalization of the coupled engine leaves one-DOF
assemblies bit-for-bit as they were.

No independent route exists for "the same numbers as before", so the reference arrays
(tests/data/coupled_1dof_main.npz) were computed from main (commit 2db070e) BEFORE the
n-DOF change, by tests/data/make_coupled_1dof_main.py, and checked in; the runs here go
through the generalized engine (coordinate slots, the same event loop and recording)
and must reproduce them exactly.

The integrated quantities (the time grid, every coordinate and rate, the loss
integrals) must match bit for bit.  The channels recorded from them (poses, forces,
reactions, energies) are since solved in one vectorized position solve per assembly
(``coupled._sample_states``) instead of one solve per sample, which changes them by
round-off only: they must match to 1e-10 of their family's largest value (all
reactions, all energies, ...).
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


def _integrated(name: str) -> bool:
    """Whether channel ``name`` is a state of the integration (or its time grid)."""
    return (name in ("t", "theta", "omega", "energy.dissipated", "energy.contact",
                     "energy.friction", "energy.impact")
            or (name.startswith("assembly.") and name.endswith((".theta", ".omega")))
            or name.endswith(".dissipated") or (name.startswith("friction.") and
            name.endswith(".energy")))


def _family(name: str) -> str:
    """The channels compared on one scale: reactions (with the drive's), energies, ..."""
    head = name.split(".")[0]
    return "reaction" if head in ("drive_reaction", "latch") else head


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
    scale: dict[str, float] = {}
    for name in names:
        fam = _family(name)
        scale[fam] = max(scale.get(fam, 0.0), float(np.max(np.abs(DATA[key + name]))))
    for name in names:
        want = DATA[key + name]
        if _integrated(name):
            np.testing.assert_array_equal(got[name], want, err_msg=name)
        else:
            tol = 1e-10 * (scale[_family(name)] + np.abs(want))
            assert np.all(np.abs(got[name] - want) <= tol), name
    assert r.settings["degrees_of_freedom"] == dict.fromkeys(r.settings["assemblies"], 1)
