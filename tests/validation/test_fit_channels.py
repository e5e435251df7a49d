"""The fit's table provider against the exact provider on the same kernel run.

:func:`toggledyn.dynamics.trajectory.channels_at` reads channels off a kernel run (the
dense output for each assembly's coordinate, the tables' splines for the channel);
:func:`toggledyn.dynamics.trajectory.result_of` records the same run's channels with
the coupled engine's recorder, which solves the exact kinematics at every sample.  On
the reference breaker's closing (coupled friction, contacts, impacts, latching) they
must agree to 1e-6 m (1e-6 rad) at every recorded sample — in fact to the tables'
accuracy, about 1e-10.
"""

from __future__ import annotations

import numpy as np

import toggledyn as td
from toggledyn.breaker.results import open_positions, pole_travel
from toggledyn.dynamics.engine import tables_for
from toggledyn.dynamics.trajectory import channels_at, result_of

CHANNELS = ["joint.guide1.coordinate", "joint.guide3.coordinate", "body.shaft.angle",
            "body.link3.x", "theta"]


def test_table_provider_matches_the_exact_provider_on_the_breaker_closing() -> None:
    mech = td.load_model("vacuum-breaker")
    tab = tables_for(mech, "close", channels=("body.shaft.angle", "body.link3.x"))
    p = tab.start(mech)._replace(rtol=1e-8, atol=1e-11)
    run = tab.run(p, record=512)
    assert run.status in ("rest", "t_end")
    assert run.t_final > 0.03
    res = result_of(tab, run, tab.co, n_out=201, recorder="exact")
    assert res.settings["recorded_by"] == "exact"
    got = channels_at(tab, run, CHANNELS, res.t)
    for i, name in enumerate(CHANNELS):
        ref = res["theta"] if name == "theta" else res.channels[name]
        assert np.ptp(ref) > 1e-3, name  # every channel moves
        assert np.max(np.abs(got[i] - ref)) < 1e-6, name
    # between the samples too: the table provider at the midpoints of the recorded
    # samples against linear interpolation of the exact samples is at most the
    # interpolation's own error (second-order in the 250 µs spacing)
    mid = 0.5 * (res.t[1:] + res.t[:-1])
    x_mid = channels_at(tab, run, ["joint.guide1.coordinate"], mid)[0]
    lin = np.interp(mid, res.t, res.channels["joint.guide1.coordinate"])
    assert np.max(np.abs(x_mid - lin)) < 1e-4
    # the pole travel the fit forms is the breaker results' travel from the open position
    x = res.channels["joint.guide1.coordinate"]
    x_open = open_positions(mech)["pole1"]
    trv = pole_travel(got[0], x_open=float(got[0][0]), x_start=float(got[0][0]),
                      kind="closing")
    np.testing.assert_allclose(trv, x - x_open, atol=1e-9)
    # before the release and after the end: the start and the final state
    edge = channels_at(tab, run, ["joint.guide1.coordinate"], np.array([-1e-3, 10.0]))[0]
    assert abs(edge[0] - x[0]) < 1e-9
    assert abs(edge[1] - x[-1]) < 1e-9
