"""The paper's eq. 9 split of an impact loss (Rayleigh): share (v/c)/50 to vibration."""

from __future__ import annotations

import pytest

import toggledyn as td
from toggledyn.dynamics.impacts import rayleigh_split
from toggledyn.model.elements import HardStop


def test_split_of_a_linear_stop() -> None:
    mech = td.load_model("slider-crank-toggle")
    hs = HardStop("s", "point.plunger.C.x", max=0.2, wave_speed=5000.0)
    data, text = rayleigh_split(mech, hs, gap_speed=-2.0, kinetic_before=3.0, loss=2.5)
    frac = (2.0 / 5000.0) / 50.0
    assert data["rayleigh_fraction"] == pytest.approx(frac)
    assert data["vibration_J"] == pytest.approx(frac * 3.0)
    assert data["deformation_J"] == pytest.approx(2.5 - frac * 3.0)
    assert "vibration" in text


def test_angular_stop_needs_a_radius_and_clamp_impacts_carry_the_split() -> None:
    mech = td.load_model("toggle-clamp")
    hs = mech.hard_stops[0]
    assert rayleigh_split(mech, HardStop("s", hs.output, min=0.0, wave_speed=5000.0),
                          1.0, 1.0, 1.0) == ({}, "")
    r = td.simulate(mech, friction="off")
    ev = next(e for e in r.events if e.kind == "impact")
    v = abs(ev.data["gap_speed_before"]) * hs.radius
    assert ev.data["contact_speed_m_s"] == pytest.approx(v)
    assert ev.data["vibration_J"] == pytest.approx(
        min(ev.data["loss_J"], (v / hs.wave_speed) / 50.0 * ev.data["kinetic_before_J"]))
