"""Trip-free operation of the reference breaker: a trip after contact touch releases
the latch, the main linkage moves with two degrees of freedom and the contacts part.

Checks are physical and independent of the numbers computed: the contacts touched
before the trip and are open at the end, they part after the trip, the pole travel
never exceeds the closed position by more than the wipe allows, the books close (the
energy ledger of the whole run, both phases) to <= 1e-6 J, and the engine that ran is
declared.  The full window (a trip at every 10 % of the stroke) is
benchmarks/trip_free_window.py.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import pytest

import toggledyn.examples as examples
from toggledyn.breaker.tripfree import trip_free_results
from toggledyn.dynamics.coupled import CoupledSettings
from toggledyn.dynamics.tripfree import Trip, simulate_trip_free
from toggledyn.errors import ModelError, OptionError
from toggledyn.model.loader import load_model

MODEL = Path(examples.__file__).parent / "vacuum-breaker.toml"


def test_trip_after_touch_parts_the_contacts_and_closes_the_books() -> None:
    mech = load_model(MODEL)
    trip = Trip.parse("18.3 ms")  # 60 % of the 30.4 ms closing stroke, after touch (17.1 ms)
    r = simulate_trip_free(mech, trip, t_end=0.022, settings=CoupledSettings(n_out=101))
    res = trip_free_results(r, mech)
    assert r.settings["engine"] == "coupled"
    assert r.settings["provider"] == "exact"
    assert r.settings["trip_free"]["released"] == ["latch"]
    assert r.settings["degrees_of_freedom"]["crank_pivot"] == 2
    assert res.trip_time_s == pytest.approx(0.0183, abs=1e-12)
    assert res.touched
    assert res.parted
    assert res.parting_time_s > res.trip_time_s
    # the latch really moves after the trip, not before
    lat = r.channels["assembly.latch_pivot.theta"]
    before = r.t < res.trip_time_s
    assert np.ptp(lat[before]) == 0.0
    assert np.ptp(lat[~before]) > 0.01
    assert res.max_travel_m < 0.010 + 0.003 + 1e-3  # gap + wipe (+ cage play)
    assert math.isfinite(res.closure_J)
    assert res.closure_J <= 1e-6
    kinds = [e.kind for e in r.events]
    assert "trip" in kinds
    d = res.as_dict()
    for key in ("parted", "parting_time_s", "max_travel_m", "opening_speed_m_s"):
        assert key in d


def test_trip_instants_are_read_with_units_and_checked() -> None:
    assert Trip.parse("10ms") == Trip("time", 0.01)
    assert Trip.parse("5 mm") == Trip("travel", 0.005)
    with pytest.raises(ModelError, match="time"):
        Trip.parse("5 kg")
    with pytest.raises(ModelError, match=">= 0"):
        Trip("time", -1.0)


def test_trip_free_refuses_the_tabulated_engine_and_opening() -> None:
    from toggledyn.breaker.cli import cmd_close, cmd_open

    args = argparse.Namespace(model=str(MODEL), trip_at="10ms", engine="tabulated",
                              measured=None, spec=None)
    with pytest.raises(OptionError, match="coupled engine"):
        cmd_close(args)
    with pytest.raises(OptionError, match="toggledyn close"):
        cmd_open(args)
