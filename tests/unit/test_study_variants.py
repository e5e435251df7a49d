"""A study design's model variant: checked once, only where it differs from the model
(issue 11), with the same verdict and the same mechanism as a variant built step by
step and checked in full; the geometry key and its digest memoized by identity."""

from __future__ import annotations

import hashlib
import math
from dataclasses import replace

import pytest

import toggledyn as td
from toggledyn.design.execute import apply_design
from toggledyn.design.responses import scale_closing_energy, scale_friction
from toggledyn.design.variables import get_value, variant
from toggledyn.errors import ModelError


@pytest.fixture(scope="module")
def breaker() -> td.Mechanism:
    return td.load_model("vacuum-breaker")


def _full(mech: td.Mechanism, design: dict[str, float]) -> td.Mechanism:
    """The design's variant built the plain way: every step a mechanism checked in full."""
    out = variant(mech, {k: v for k, v in design.items() if not k.startswith("@")})
    if "@friction" in design:
        out = scale_friction(out, design["@friction"])
    if "@relaxation" in design:
        out = scale_closing_energy(out, design["@relaxation"], "preload", None)
    return replace(out)  # a fresh Mechanism: __post_init__ checks it whole


SAMPLE: dict[str, float] = {"springs.closing.preload": 1071.3, "springs.contact1.preload": 1188.0,
                            "springs.opening.preload": 1555.5, "@friction": 1.37,
                            "@relaxation": 0.93}


def test_variant_equals_the_fully_checked_one(breaker: td.Mechanism) -> None:
    v = apply_design(breaker, SAMPLE)
    assert v == _full(breaker, SAMPLE)
    assert get_value(v, "springs.closing.preload") == pytest.approx(1071.3 * 0.93)
    assert get_value(v, "joints.knee.mu") == pytest.approx(0.1 * 1.37)
    # unchanged elements are the model's own objects (what lets their checks be skipped)
    assert v.bodies is breaker.bodies
    assert v.operations is breaker.operations
    assert v.joint("guide1") is breaker.joint("guide1")  # frictionless: 0 x factor = 0
    assert v.joint("knee") is not breaker.joint("knee")


@pytest.mark.parametrize(("design", "where", "what"), [
    ({"springs.closing.stiffness": -5.0}, "spring closing", "stiffness must be >= 0"),
    ({"springs.contact2.preload": math.nan}, "springs.contact2.preload", "not finite"),
    ({"@friction": 20.0}, "joint crank_pivot.mu", "mu must lie in"),
    ({"joints.knee.pin_radius": -1e-3}, "joint knee", "pin_radius must be >= 0"),
    ({"contacts.fixed1.stiffness": 0.0}, "contact fixed1", "stiffness must be > 0"),
    ({"hard_stops.toggle_stop.restitution": 1.5}, "hard stop toggle_stop",
     "restitution must be in"),
])
def test_a_bad_value_in_a_design_is_a_clear_error(breaker: td.Mechanism,
                                                  design: dict[str, float], where: str,
                                                  what: str) -> None:
    with pytest.raises(ModelError, match=what) as got:
        apply_design(breaker, {**SAMPLE, **design})
    assert where in str(got.value)
    with pytest.raises(ModelError, match=what):  # the full check says the same
        _full(breaker, {**SAMPLE, **design})


def test_a_changed_pin_radius_is_checked_against_the_geometry(breaker: td.Mechanism) -> None:
    """Pin radii that overlap their link: _check_geometry runs for a changed pin."""
    with pytest.raises(ModelError, match="would overlap"):
        apply_design(breaker, {"joints.knee.pin_radius": 0.5})


def test_a_changed_ground_point_is_checked(breaker: td.Mechanism) -> None:
    """A design that moves a ground pivot onto another of its assembly gets the full
    geometry check (the variant's ground is not the model's)."""
    o1 = breaker.ground["O1"]
    design = {"ground.O4[0]": o1[0], "ground.O4[1]": o1[1]}
    for build in (apply_design, _full):
        with pytest.raises(ModelError, match=r"ground pivots ground\.O1 .* coincide"):
            build(breaker, design)
    moved = apply_design(breaker, {"ground.O4[0]": o1[0] + 1e-3})
    assert moved.ground["O4"] == (o1[0] + 1e-3, breaker.ground["O4"][1])


def test_geometry_digest_is_the_digest_of_the_key(breaker: td.Mechanism) -> None:
    from toggledyn.dynamics.tabulated import geometry_digest, geometry_key

    v = apply_design(breaker, SAMPLE)
    moved = apply_design(breaker, {"bodies.crank.mass": 1.25 * breaker.body("crank").mass})
    for mech in (breaker, v, moved):
        for op in ("close", "open"):
            key = geometry_key(mech, op)
            assert key == geometry_key(replace(mech), op)  # a fresh object, computed anew
            assert geometry_digest(mech, op) == hashlib.sha256(repr(key).encode()).hexdigest()
    assert geometry_key(v, "close") == geometry_key(breaker, "close")  # forces only
    assert geometry_digest(moved, "close") != geometry_digest(breaker, "close")
