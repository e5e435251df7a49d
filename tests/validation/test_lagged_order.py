"""Observed convergence orders of the two friction schemes with fixed-step RK4.

Reference: a coupled adaptive solution (DOP853, rtol 1e-13) of the same operation to
the same end time.  The lagged scheme (friction magnitudes held from the previous step)
must converge at first order, the coupled scheme at RK4's fourth order.

The window is t ∈ [0, 25 ms], before the first point where the friction law is not
smooth (the fourbar's joint D reverses at ≈ 32.1 ms; the slider-crank guide's normal
force changes sign at ≈ 29.6 ms and its workpiece spring engages at ≈ 36.6 ms).  Across
such a kink fixed-step RK4 makes an O(h²) local error and the coupled scheme's observed
order is erratic — see benchmarks/study_lagged_vs_coupled.py and
docs/friction-schemes.md for the near-stop window.
"""

from __future__ import annotations

import itertools
import math
from functools import cache

import pytest

import toggledyn as td

EXAMPLES = ("fourbar-toggle", "slider-crank-toggle")
T_END = 0.025  # s
DTS = (4e-4, 2e-4, 1e-4)


@cache
def reference(name: str) -> tuple[float, float]:
    r = td.simulate(td.load_model(name), friction="coupled", stops=(), t_end=T_END,
                    integrator=td.Adaptive(rtol=1e-13, atol=1e-15, n_out=3))
    return float(r.theta[-1]), r.friction_loss["total"]


def errors(name: str, scheme: str) -> tuple[list[float], list[float]]:
    th_ref, loss_ref = reference(name)
    e_th, e_loss = [], []
    for dt in DTS:
        r = td.simulate(td.load_model(name), friction=scheme, stops=(), t_end=T_END,
                        integrator=td.RK4(dt=dt, max_samples=3))
        assert r.status == "t_end"
        e_th.append(abs(float(r.theta[-1]) - th_ref))
        e_loss.append(abs(r.friction_loss["total"] - loss_ref))
    return e_th, e_loss


def observed(errs: list[float]) -> list[float]:
    return [math.log2(a / b) for a, b in itertools.pairwise(errs)]


@pytest.mark.parametrize(("scheme", "lo", "hi"), [("lagged", 0.8, 1.3), ("coupled", 3.5, 4.5)])
@pytest.mark.parametrize("name", EXAMPLES)
def test_observed_order(name: str, scheme: str, lo: float, hi: float) -> None:
    """Reference: coupled adaptive solution at rtol 1e-13 (its error, ≈ 5e-12 rad for the
    fourbar, is < 10 % of the smallest coupled error used).  dt = 4e-4, 2e-4, 1e-4 s to
    25 ms; the two successive orders of the θ(t_end) error and of the friction-loss error
    must lie in [0.8, 1.3] (lagged) or [3.5, 4.5] (coupled)."""
    e_th, e_loss = errors(name, scheme)
    p_th, p_loss = observed(e_th), observed(e_loss)
    print(f"{name} {scheme}: errors θ {[f'{e:.2e}' for e in e_th]} orders "
          f"{[round(p, 2) for p in p_th]}; loss {[f'{e:.2e}' for e in e_loss]} orders "
          f"{[round(p, 2) for p in p_loss]}")
    for p in (*p_th, *p_loss):
        assert lo <= p <= hi, (p_th, p_loss)
