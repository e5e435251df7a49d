"""Bad input gives a clear error: the right exception type, the element at fault named,
and a hint on how to fix it.

Most cases start from the bundled four-bar model file (parsed with tomllib by the
``fourbar_dict`` fixture), change one thing and build it with ``td.model_from_dict``.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest

import toggledyn as td

Model = dict[str, Any]


def build(d: Model) -> td.Dynamics:
    """Validate the model dict and compile its first operation (mobility, assembly)."""
    return td.Dynamics(td.model_from_dict(d))


# ----------------------------------------------------------------- references and names
def test_unknown_body_in_point_reference(fourbar_dict: Model) -> None:
    fourbar_dict["joints"]["B"]["b"] = "coupl.B"
    with pytest.raises(td.ModelError) as exc:
        td.model_from_dict(fourbar_dict)
    msg = str(exc.value)
    assert "joint B" in msg            # the element
    assert "'coupl'" in msg
    assert "unknown body" in msg
    assert "bodies are: coupler, crank, rocker" in msg   # the hint


def test_unknown_point(fourbar_dict: Model) -> None:
    fourbar_dict["joints"]["C"]["a"] = "coupler.X"
    with pytest.raises(td.ModelError) as exc:
        td.model_from_dict(fourbar_dict)
    msg = str(exc.value)
    assert "joint C" in msg
    assert "'X'" in msg
    assert "'coupler'" in msg
    assert "its points are: B, C" in msg


def test_unknown_ground_point_in_spring(fourbar_dict: Model) -> None:
    fourbar_dict["springs"]["drive"]["a"] = "ground.Q"
    with pytest.raises(td.ModelError) as exc:
        td.model_from_dict(fourbar_dict)
    msg = str(exc.value)
    assert "drive" in msg
    assert "'Q'" in msg
    assert "ground points are: A, D, S" in msg


def test_malformed_point_reference(fourbar_dict: Model) -> None:
    fourbar_dict["joints"]["B"]["a"] = "crankB"
    with pytest.raises(td.ModelError) as exc:
        td.model_from_dict(fourbar_dict)
    msg = str(exc.value)
    assert "joint B" in msg
    assert "'crankB'" in msg
    assert "body.point" in msg


def test_duplicate_name_body_and_joint(fourbar_dict: Model) -> None:
    fourbar_dict["joints"]["crank"] = fourbar_dict["joints"].pop("A")
    fourbar_dict["operations"][0]["coordinate"] = "crank"
    with pytest.raises(td.ModelError) as exc:
        td.model_from_dict(fourbar_dict)
    msg = str(exc.value)
    assert "duplicate name 'crank'" in msg
    assert "joint crank" in msg
    assert "already used by a body" in msg
    assert "must be unique" in msg


def test_duplicate_name_python_api() -> None:
    body = td.Body("link", 1.0, 1e-3, points={"O": (0.0, 0.0)})
    with pytest.raises(td.ModelError, match=r"duplicate name 'link'.*already used by a body"):
        td.Mechanism("m", bodies=(body,), joints=(td.Revolute("link", "ground.O", "link.O"),),
                     ground={"O": (0.0, 0.0)})


# ----------------------------------------------------------------- values
@pytest.mark.parametrize("mass", ["0 g", 0, -0.06, "-60 g"])
def test_zero_or_negative_mass(fourbar_dict: Model, mass: object) -> None:
    fourbar_dict["bodies"]["crank"]["mass"] = mass
    with pytest.raises(td.ModelError) as exc:
        td.model_from_dict(fourbar_dict)
    msg = str(exc.value)
    assert "body crank" in msg
    assert "mass must be > 0" in msg
    assert "give the link's real mass" in msg


def test_zero_mass_python_api() -> None:
    with pytest.raises(td.ModelError, match=r"body disk: mass must be > 0"):
        td.Mechanism("m", bodies=(td.Body("disk", 0.0, 1e-3, points={"O": (0.0, 0.0)}),),
                     joints=(td.Revolute("pin", "ground.O", "disk.O"),), ground={"O": (0, 0)})


def test_negative_inertia(fourbar_dict: Model) -> None:
    fourbar_dict["bodies"]["coupler"]["inertia"] = "-62 kg*mm^2"
    with pytest.raises(td.ModelError) as exc:
        td.model_from_dict(fourbar_dict)
    msg = str(exc.value)
    assert "body coupler" in msg
    assert "inertia must be >= 0" in msg
    assert "-6.2e-05" in msg


def test_negative_stiffness(fourbar_dict: Model) -> None:
    fourbar_dict["springs"]["drive"]["stiffness"] = "-500 N/m"
    with pytest.raises(td.ModelError, match=r"spring drive: stiffness must be >= 0"):
        td.model_from_dict(fourbar_dict)


# ----------------------------------------------------------------- mobility and assembly
def test_mobility_too_high_when_a_joint_is_removed(fourbar_dict: Model) -> None:
    """3 bodies, 3 pins: Grübler 3·3 − 6 = 3 and the Jacobian rank also gives 3."""
    del fourbar_dict["joints"]["D"]
    mech = td.model_from_dict(fourbar_dict)  # structurally valid ...
    with pytest.raises(td.ModelError) as exc:
        td.Dynamics(mech)                    # ... but not a one-dof mechanism
    msg = str(exc.value)
    assert "operation snap" in msg
    assert "Grübler count gives 3" in msg
    assert "Jacobian rank gives 3" in msg
    assert "add a joint or lock a body" in msg


def test_mobility_too_low_with_an_extra_joint(fourbar_dict: Model) -> None:
    """A redundant fifth pin: Grübler 9 − 10 = −1 while the Jacobian rank still gives 1."""
    fourbar_dict["joints"]["D2"] = {"type": "revolute", "a": "ground.D", "b": "rocker.D"}
    with pytest.raises(td.ModelError) as exc:
        build(fourbar_dict)
    msg = str(exc.value)
    assert "operation snap" in msg
    assert "Grübler count gives -1" in msg
    assert "Jacobian rank gives 1" in msg
    assert "remove a joint" in msg
    assert "redundant" in msg


def test_does_not_assemble_coupler_too_short(fourbar_dict: Model) -> None:
    """Coupler 30 mm: |AD| = 100 mm > 30 + 30 + 60 mm is impossible to close."""
    fourbar_dict["bodies"]["coupler"]["points"]["C"] = ["30 mm", "0 mm"]
    fourbar_dict["bodies"]["coupler"]["cg"] = ["15 mm", "0 mm"]
    with pytest.raises(td.AssemblyError) as exc:
        build(fourbar_dict)
    msg = str(exc.value)
    assert "operation 'snap'" in msg
    assert "does not assemble" in msg
    m = re.search(r"residual ([0-9.eE+-]+)", msg)
    assert m is not None
    assert float(m.group(1)) > 1e-3
    assert exc.value.residual is not None
    assert exc.value.residual > 1e-3
    assert exc.value.joint in ("B", "C")
    assert f"'{exc.value.joint}'" in msg
    assert "check the joint points and body poses" in msg


def test_does_not_assemble_at_unreachable_theta0(fourbar_dict: Model) -> None:
    """Driven from the rocker, whose range ends at 146.44° (crank and coupler folded),
    θ0 = 170° cannot be reached."""
    fourbar_dict["operations"] = [{"name": "rock", "coordinate": "D", "theta0": "170 deg"}]
    with pytest.raises(td.AssemblyError) as exc:
        build(fourbar_dict)
    msg = str(exc.value)
    assert "operation 'rock'" in msg
    assert "θ0 = 2.96706" in msg
    assert "residual" in msg
    assert "choose θ0 inside the reachable range" in msg


# ----------------------------------------------------------------- units and file format
def test_length_given_for_a_mass(fourbar_dict: Model) -> None:
    fourbar_dict["bodies"]["crank"]["mass"] = "3 m"
    with pytest.raises(td.UnitError) as exc:
        td.model_from_dict(fourbar_dict)
    msg = str(exc.value)
    assert "bodies.crank.mass" in msg
    assert "mass is expected" in msg
    assert "[length]" in msg
    assert "e.g. '0.4 kg'" in msg
    assert isinstance(exc.value, td.ModelError)  # UnitError is a ModelError


def test_unit_error_in_a_vector_names_the_component(fourbar_dict: Model) -> None:
    fourbar_dict["ground"]["S"] = ["60 mm", "-50 N"]
    with pytest.raises(td.UnitError, match=r"ground\.S\[1\].*length is expected"):
        td.model_from_dict(fourbar_dict)


@pytest.mark.parametrize("text", ["500 N/mm/bananas", "five hundred", "500 N//m"])
def test_unparsable_unit_string(fourbar_dict: Model, text: str) -> None:
    fourbar_dict["springs"]["drive"]["stiffness"] = text
    with pytest.raises(td.UnitError) as exc:
        td.model_from_dict(fourbar_dict)
    msg = str(exc.value)
    assert "springs.drive.stiffness" in msg
    assert repr(text) in msg
    assert "1.2 kN/m" in msg  # an example of what to write


def test_unknown_key_typo(fourbar_dict: Model) -> None:
    fourbar_dict["springs"]["drive"]["stifness"] = fourbar_dict["springs"]["drive"].pop(
        "stiffness")
    with pytest.raises(td.ModelError) as exc:
        td.model_from_dict(fourbar_dict)
    msg = str(exc.value)
    assert "springs.drive" in msg
    assert "unknown key(s) stifness" in msg
    assert "allowed:" in msg
    assert "stiffness" in msg.split("allowed:")[1]


def test_unknown_key_in_body_and_top_level(fourbar_dict: Model) -> None:
    fourbar_dict["bodies"]["rocker"]["intertia"] = "1 kg*mm^2"
    with pytest.raises(td.ModelError, match=r"bodies\.rocker: unknown key\(s\) intertia"):
        td.model_from_dict(fourbar_dict)
    del fourbar_dict["bodies"]["rocker"]["intertia"]
    fourbar_dict["gravitiy"] = [0, 0]
    with pytest.raises(td.ModelError, match=r"model: unknown key\(s\) gravitiy; allowed"):
        td.model_from_dict(fourbar_dict)


def test_missing_required_key(fourbar_dict: Model) -> None:
    del fourbar_dict["bodies"]["crank"]["inertia"]
    with pytest.raises(td.ModelError, match=r"bodies\.crank: missing required key\(s\) inertia"):
        td.model_from_dict(fourbar_dict)


def test_missing_model_file(tmp_path: Path) -> None:
    missing = tmp_path / "no-such-model.toml"
    with pytest.raises(td.ModelError) as exc:
        td.load_model(str(missing))
    msg = str(exc.value)
    assert str(missing) in msg
    assert "fourbar-toggle" in msg  # lists the bundled examples as the alternative


def test_missing_model_file_low_level_loader(tmp_path: Path) -> None:
    from toggledyn.model.loader import load_model

    missing = tmp_path / "no-such-model.toml"
    with pytest.raises(td.ModelError, match=r"model file .*no-such-model\.toml.* not found"):
        load_model(missing)


def test_invalid_toml_file(tmp_path: Path) -> None:
    bad = tmp_path / "broken.toml"
    bad.write_text("name = 'x'\n[bodies\n", encoding="utf-8")
    with pytest.raises(td.ModelError, match=r"broken\.toml: not valid TOML"):
        td.load_model(str(bad))


def test_unknown_example_name() -> None:
    with pytest.raises(td.ModelError) as exc:
        td.load_model("fourbar-togle")
    msg = str(exc.value)
    assert "'fourbar-togle'" in msg
    assert "fourbar-toggle, slider-crank-toggle" in msg
    with pytest.raises(td.ModelError, match=r"no bundled example 'nope'; examples are"):
        td.example_path("nope")


@pytest.mark.parametrize("output", ["body.nope.angle", "rocker.angle", "spring.drive.speed"])
def test_stop_condition_with_unknown_output(fourbar_dict: Model, output: str) -> None:
    fourbar_dict["operations"][0]["stops"][0]["output"] = output
    fourbar_dict["operations"][0]["stops"][0]["value"] = 0.1
    with pytest.raises(td.ModelError) as exc:
        td.model_from_dict(fourbar_dict)
    msg = str(exc.value)
    assert "operation snap" in msg
    assert f"unknown output {output!r}" in msg
    assert "body.NAME.angle" in msg  # the list of valid channel forms


def test_operation_coordinate_must_be_a_joint(fourbar_dict: Model) -> None:
    fourbar_dict["operations"][0]["coordinate"] = "crank"
    with pytest.raises(td.ModelError, match=r"operations\.snap\.coordinate.*joints are: A, B"):
        td.model_from_dict(fourbar_dict)


def test_unknown_operation_name() -> None:
    mech = td.load_model("fourbar-toggle")
    with pytest.raises(td.ModelError, match=r"no operation named 'close'; the model has: snap"):
        td.Dynamics(mech, "close")
