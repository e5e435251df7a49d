"""Design variables by model path and model variants.

References: the values written in the bundled model files (read back through the
path), and the closed-form quarter period (π/2)·sqrt(J/k) of a rotor on a torsion
spring for a variant of the stiffness.
"""

from __future__ import annotations

import math

import pytest

import toggledyn as td
from toggledyn.design import DesignVariable, get_value, variant


def test_paths_read_the_model_file_values() -> None:
    """Values as written in fourbar-toggle.toml (SI)."""
    m = td.load_model("fourbar-toggle")
    assert get_value(m, "springs.drive.stiffness") == 500.0
    assert get_value(m, "bodies.crank.points.B[0]") == pytest.approx(0.030)
    assert get_value(m, "bodies.crank.mass") == pytest.approx(0.060)
    assert get_value(m, "ground.S[1]") == pytest.approx(-0.050)
    assert get_value(m, "joints.A.mu") == 0.15
    assert get_value(m, "joints.B.pin_radius") == pytest.approx(0.0025)
    assert get_value(m, "operations.snap.theta0") == pytest.approx(math.radians(120))
    assert get_value(m, "gravity[1]") == pytest.approx(-9.80665)


def test_variant_is_a_new_validated_model() -> None:
    """Changed values read back in SI (units accepted); the original is untouched."""
    m = td.load_model("fourbar-toggle")
    v = variant(m, {"springs.drive.stiffness": "1.2 kN/m", "bodies.crank.points.B[0]": "32 mm",
                    "joints.A.mu": 0.2, "ground.S[1]": "-55 mm", "gravity[1]": 0.0,
                    "operations.snap.theta0": "110 deg"})
    assert get_value(v, "springs.drive.stiffness") == pytest.approx(1200.0)
    assert get_value(v, "bodies.crank.points.B[0]") == pytest.approx(0.032)
    assert get_value(v, "ground.S[1]") == pytest.approx(-0.055)
    assert v.gravity == (0.0, 0.0)
    assert get_value(v, "operations.snap.theta0") == pytest.approx(math.radians(110))
    assert get_value(m, "springs.drive.stiffness") == 500.0
    assert get_value(m, "ground.S[1]") == pytest.approx(-0.050)


def test_variant_changes_the_dynamics_as_theory_says() -> None:
    """A rotor (J) on a torsion spring (k) released at 0.3 rad reaches 0 after
    (π/2)·sqrt(J/k); quadrupling k through a variant halves that time (1e-8 rel)."""
    J, k = 2e-4, 0.8
    rotor = td.Body("rotor", 0.1, J)
    mech = td.Mechanism(
        "rotor", (rotor,), (td.Revolute("pin", "ground.O", "rotor.cg"),),
        ground={"O": (0.0, 0.0)},
        forces=(td.TorsionSpring("spring", "pin", k, free_angle=0.0),),
        operations=(td.Operation("swing", "pin", 0.3, t_end=1.0,
                                 stops=(td.StopCondition("theta", 0.0, -1),)),))
    for scale in (1.0, 4.0):
        v = variant(mech, {"torsion_springs.spring.stiffness": k * scale})
        res = td.simulate(v)
        expected = 0.5 * math.pi * math.sqrt(J / (k * scale))
        assert res.t_end == pytest.approx(expected, rel=1e-8)


@pytest.mark.parametrize(("changes", "match"), [
    ({"springs.drive.stiff": 1.0}, "no numeric field 'stiff'"),
    ({"springs.drive.stiffness": "3 kg"}, "stiffness is expected"),
    ({"bodies.crank.mass": -1.0}, "mass must be > 0"),
    ({"bodies.nope.mass": 1.0}, "no bodies element named 'nope'"),
    ({"bodies.crank.points.Z[0]": 1.0}, "points.NAME"),
    ({"bodies.crank.cg": 1.0}, "add a component"),
    ({"nonsense": 1.0}, "unknown table"),
])
def test_bad_paths_and_values(changes: dict[str, object], match: str) -> None:
    with pytest.raises(td.ModelError, match=match):
        variant(td.load_model("fourbar-toggle"), changes)


def test_design_variable_bounds() -> None:
    with pytest.raises(td.ModelError, match="lower bound"):
        DesignVariable("springs.drive.stiffness", 600.0, 400.0)


def test_variant_units_follow_the_element_kind() -> None:
    """Torsion-spring stiffness in N·m/rad, a stop limit on an angle in deg, a contact."""
    import math

    import toggledyn as td
    from toggledyn.design.variables import get_value, variant

    m = td.load_model("toggle-clamp")
    m2 = variant(m, {"torsion_springs.handle_spring.stiffness": "2 N*m/rad",
                     "hard_stops.handle_stop.min": "5 deg"})
    assert get_value(m2, "torsion_springs.handle_spring.stiffness") == 2.0
    assert m2.hard_stops[0].min == math.radians(5.0)
    b = variant(td.load_model("vacuum-breaker"), {"contacts.fixed1.restitution": 0.5})
    assert get_value(b, "contacts.fixed1.restitution") == 0.5
