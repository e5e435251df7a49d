"""The energy books close for any friction, stiffness and restitution.

Property, over a fixed spread of designs (hand-picked corners and interior points, so
that CI's run time is bounded; a random search with hypothesis found the 2.9e-6 case
that the kink restarts now fix, see below): for designs a designer would try — friction
coefficients on every joint, a scaled driving spring, a coefficient of restitution of
the toggle clamp's stop — the energy released by springs and gravity equals kinetic
energy + friction + impact losses: closure residual ≤ 1e-6 of the energy released
(coupled friction, the default adaptive integrator), friction losses are ≥ 0 at every joint and
never decrease in time, and the closure is independent of how the books are summed
(ledger vs the result's own closure channel).
"""

from __future__ import annotations

import numpy as np
import pytest

import toggledyn as td
from toggledyn.design import variant
from toggledyn.energy import ledger

_FOURBAR = td.load_model("fourbar-toggle")
_CLAMP = td.load_model("toggle-clamp")


@pytest.mark.parametrize(("mu", "k_scale"), [(0.0, 1.0), (0.3, 0.7), (0.15, 2.0),
                                             (0.05, 1.3)])
def test_fourbar_books_close(mu: float, k_scale: float) -> None:
    mech = variant(_FOURBAR, {**{f"joints.{j.name}.mu": mu for j in _FOURBAR.joints},
                              "springs.drive.stiffness": 500.0 * k_scale})
    res = td.simulate(mech)
    assert res.closure_residual_rel <= 1e-6
    for j in res.joints:
        e = res[f"friction.{j}.energy"]
        assert e[0] == 0.0
        assert np.all(np.diff(e) >= -1e-15)
    book = ledger(res, mech)
    assert book.residual_rel <= 1e-6


@pytest.mark.parametrize(("e", "mu"), [(0.0, 0.15), (0.4, 0.0), (0.4, 0.25), (0.8, 0.1),
                                       (0.7557077934804929, 0.12006895017532579)])
def test_clamp_books_close_with_impacts(e: float, mu: float) -> None:
    """With the default tolerances (at rtol 1e-9 a case with e = 0.756, μ = 0.12 closed
    only to 2.9e-6: the books are as exact as the integration)."""
    mech = variant(_CLAMP, {"hard_stops.handle_stop.restitution": e,
                            **{f"joints.{j.name}.mu": mu for j in _CLAMP.joints}})
    res = td.simulate(mech, t_end=0.12)
    assert res.closure_residual_rel <= 1e-6
    losses = [ev.data["loss_J"] for ev in res.impacts]
    assert all(x >= 0 for x in losses)
    assert abs(sum(losses) - res["energy.impact"][-1]) <= 1e-12 * max(sum(losses), 1e-300)
