"""A small, light mechanism gains digits as rtol tightens (issue 12, part 3).

The slider-crank of ``benchmarks/accuracy_small.py`` (crank 10 mm, rod 30 mm, grams)
against the quadrature reference of ``benchmarks/linkage_references.py`` (numpy/scipy
only): with the loop closure relative to the mechanism's size and tied to the
integrator's tolerance, the error at rtol 1e-13 is below 1e-12 rad — with the former
absolute 1e-12 m closure it stalled near 1e-11 rad.  The full table is the benchmark's.
"""

from __future__ import annotations

import numpy as np
from benchmark_module import benchmark_module

import toggledyn as td
from toggledyn.model.loader import model_from_dict


def test_digits_come_from_the_integrator() -> None:
    sc, ref, th0 = benchmark_module("accuracy_small").small_slider_crank()
    mech = model_from_dict(sc.model(th0, 0.0, 0.01))
    times = [0.0, 0.0025, 0.005, 0.0075, 0.01]
    err = {}
    for rtol in (1e-8, 1e-13):
        r = td.simulate(mech, rtol=rtol, atol=rtol * 1e-3, t_out=times, friction="off",
                        stops=())
        assert np.degrees(r.theta[-1]) > 250.0  # through the slider's inner dead centre
        err[rtol] = max(abs(ref.angle_error(t, th)) for t, th in zip(r.t[1:], r.theta[1:],
                                                                       strict=True))
        w = max(abs(ref.omega(th) - om) / abs(om) for th, om in zip(r.theta[1:], r.omega[1:],
                                                                    strict=True))
        assert w < 2e3 * rtol, (rtol, w)
        assert r.closure_residual_rel < 2e3 * rtol
        assert r.settings["closure_tol_m"] <= 1e-12 * 0.1  # relative to the 87 mm size
    assert err[1e-13] < 1e-12, err
    assert err[1e-8] / err[1e-13] > 1e4, err
