"""Unit conversion at the edges: ``to_si`` against hand-computed SI values."""

from __future__ import annotations

import math

import pytest

import toggledyn as td
from toggledyn.model.units import to_si


@pytest.mark.parametrize(
    ("text", "dimension", "expected"),
    [
        ("35 mm", "length", 0.035),
        ("1.2 kN/m", "stiffness", 1200.0),
        ("30 deg", "angle", math.pi / 6),
        ("250 g*mm^2", "inertia", 250e-3 * 1e-6),
        ("0.8 N*m/rad", "rotational_stiffness", 0.8),
        ("60 g", "mass", 0.06),
        ("6 kg*mm^2", "inertia", 6e-6),
        ("50 ms", "time", 0.05),
        ("2.5 N*m", "torque", 2.5),
        ("5 N*s/m", "damping", 5.0),
        ("0.01 N*m*s/rad", "rotational_damping", 0.01),
        ("-9.80665 m/s^2", "acceleration", -9.80665),
        ("120 rpm", "angular_velocity", 120 * 2 * math.pi / 60),
        ("3 mm/ms", "velocity", 3.0),
        ("1 kN", "force", 1000.0),
        ("0.5 in", "length", 0.0127),
        ("2 J", "energy", 2.0),
        ("0.3", "dimensionless", 0.3),
    ],
)
def test_to_si_with_units(text: str, dimension: str, expected: float) -> None:
    """Reference: hand conversion to SI; tolerance 1e-14 relative."""
    assert to_si(text, dimension, "test.field") == pytest.approx(expected, rel=1e-14)


@pytest.mark.parametrize(("value", "dimension"), [(3, "mass"), (2.5, "length"), (-1.0, "angle"),
                                                  (0, "force"), (1e-7, "inertia")])
def test_plain_numbers_are_taken_as_si(value: float, dimension: str) -> None:
    out = to_si(value, dimension, "test.field")
    assert isinstance(out, float)
    assert out == float(value)


def test_surrounding_whitespace_is_ignored() -> None:
    assert to_si(" 12 mm ", "length", "test.field") == pytest.approx(0.012, rel=1e-15)


def test_bare_number_string_for_dimensionless_and_angle() -> None:
    assert to_si("0.25", "dimensionless", "test.field") == 0.25
    assert to_si("0.25", "angle", "test.field") == 0.25


@pytest.mark.parametrize(("text", "dimension"), [("0.25", "length"), ("3", "mass"),
                                                 ("500", "stiffness")])
def test_bare_number_string_is_taken_as_si(text: str, dimension: str) -> None:
    """The code intends a number written as a string to be SI, like a plain number."""
    assert to_si(text, dimension, "test.field") == float(text)


@pytest.mark.parametrize(
    ("text", "dimension"),
    [("3 m", "mass"), ("5 N", "stiffness"), ("30 deg", "length"), ("1 kg", "inertia"),
     ("2 N*m", "force"), ("10 mm", "angle"), ("1 s", "angular_velocity")],
)
def test_dimension_mismatch_raises(text: str, dimension: str) -> None:
    with pytest.raises(td.UnitError) as exc:
        to_si(text, dimension, "bodies.crank.field")
    msg = str(exc.value)
    assert msg.startswith("bodies.crank.field: ")
    assert repr(text) in msg
    assert f"{dimension.replace('_', ' ')} is expected" in msg
    assert "(e.g. '" in msg


@pytest.mark.parametrize("bad", ["3 bananas", "kg kg kg (", "", "nan", "inf mm"])
def test_unreadable_or_non_finite_strings(bad: str) -> None:
    with pytest.raises(td.UnitError, match=r"^springs\.s\.stiffness: "):
        to_si(bad, "stiffness", "springs.s.stiffness")


@pytest.mark.parametrize("bad", [True, None, [1, 2], {"v": 1}, float("nan"), float("inf")])
def test_wrong_types_and_non_finite_numbers(bad: object) -> None:
    with pytest.raises(td.UnitError, match=r"^x\.y: "):
        to_si(bad, "length", "x.y")


def test_unknown_dimension_is_a_programming_error() -> None:
    with pytest.raises(KeyError):
        to_si("1 m", "lenght", "x")


def test_loader_converts_units_of_example() -> None:
    """The bundled four-bar's file values, converted by hand: crank mass 60 g = 0.06 kg,
    inertia 6 kg·mm² = 6e-6 kg·m², B at 30 mm, pose 120°, spring 500 N/m, free length
    40 mm, gravity −9.80665 m/s², θ0 = 120°, t_end = 100 ms.  Tolerance 1e-14 relative."""
    mech = td.load_model("fourbar-toggle")
    crank = mech.body("crank")
    assert crank.mass == pytest.approx(0.06, rel=1e-14)
    assert crank.inertia == pytest.approx(6e-6, rel=1e-14)
    assert crank.points["B"] == pytest.approx((0.03, 0.0), rel=1e-14)
    assert crank.pose[2] == pytest.approx(math.radians(120), rel=1e-14)
    spring = mech.force("drive")
    assert isinstance(spring, td.Spring)
    assert spring.stiffness == pytest.approx(500.0, rel=1e-14)
    assert spring.free_length == pytest.approx(0.04, rel=1e-14)
    assert mech.gravity == pytest.approx((0.0, -9.80665), rel=1e-14)
    op = mech.operation()
    assert op.theta0 == pytest.approx(math.radians(120), rel=1e-14)
    assert op.t_end == pytest.approx(0.1, rel=1e-14)
    assert op.stops[0].value == 0.0
    assert op.stops[0].direction == -1
