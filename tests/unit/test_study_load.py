"""Study files: what a valid file becomes (SI values, defaults) and clear errors for bad
ones (unknown keys, responses, paths, units and bounds), and the closing-energy knob.

References: the values written in the bundled model files and in the study files below;
scale_closing_energy is checked against the spring fields it must multiply.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest

import toggledyn as td
from toggledyn.design import get_value
from toggledyn.design.responses import RESPONSES, scale_closing_energy
from toggledyn.design.study import StudyError, load_study, study_from_dict
from toggledyn.errors import ModelError


def _sweep(**over: Any) -> dict[str, Any]:
    data: dict[str, Any] = {
        "kind": "sweep", "model": "fourbar-toggle", "responses": ["closed", "t_final_s"],
        "variables": [{"path": "springs.drive.stiffness", "lower": "0.4 kN/m",
                       "upper": "0.8 kN/m", "n": 3}]}
    data.update(over)
    return data


def test_units_are_converted_and_defaults_filled() -> None:
    s = study_from_dict(_sweep(simulation={"friction": "off", "t_end": "50 ms"},
                               set={"joints.A.mu": 0.2}))
    (v,) = s.variables
    assert (v.lower, v.upper, v.n) == (400.0, 800.0, 3)
    assert v.nominal == 500.0
    assert v.unit == "N/m"  # SI display unit by default
    assert s.simulation == {"friction": "off", "t_end": pytest.approx(0.05)}
    assert s.fixed == {"joints.A.mu": 0.2}
    assert s.config["method"] == "grid"
    assert get_value(s.base_mechanism(), "joints.A.mu") == 0.2


def test_model_path_relative_to_the_study_file(tmp_path: Path) -> None:
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "m.toml").write_text(
        td.example_path("fourbar-toggle").read_text(encoding="utf-8"), encoding="utf-8")
    (tmp_path / "s.toml").write_text(
        'kind = "sweep"\nmodel = "models/m.toml"\nresponses = ["closed"]\n'
        '[[variables]]\npath = "joints.A.mu"\nvalues = [0.1, 0.2]\n', encoding="utf-8")
    s = load_study(tmp_path / "s.toml")
    assert s.model_path == tmp_path / "models" / "m.toml"
    assert s.name == "s"
    assert s.default_store_path() == tmp_path / "s.sqlite"


def test_definition_hash_changes_with_the_definition() -> None:
    a = study_from_dict(_sweep())
    b = study_from_dict(_sweep())
    c = study_from_dict(_sweep(responses=["closed"]))
    assert a.definition_hash == b.definition_hash != c.definition_hash


@pytest.mark.parametrize(("data", "message"), [
    (_sweep(colour="red"), "unknown key(s) colour; allowed:"),
    (_sweep(variables=[{"path": "springs.drive.stiffness", "lower": 1, "upper": 2,
                        "stepsize": 3}]), "unknown key(s) stepsize"),
    (_sweep(responses=["closed", "speed_of_light"]), "unknown response 'speed_of_light'"),
    (_sweep(variables=[{"path": "springs.nope.stiffness", "lower": 1, "upper": 2}]),
     "no springs element named 'nope'"),
    (_sweep(variables=[{"path": "springs.drive.colour", "lower": 1, "upper": 2}]),
     "has no numeric field 'colour'"),
    (_sweep(variables=[{"path": "springs.drive.stiffness", "lower": "6 kN/m",
                        "upper": "2 kN/m"}]), "lower 6000 must be below upper 2000"),
    (_sweep(variables=[{"path": "springs.drive.stiffness", "lower": "2 mm", "upper": 3}]),
     "has units of [length] but a stiffness is expected"),
    (_sweep(variables=[{"path": "bodies.crank.mass", "lower": 0, "upper": 1}]),
     "the model is invalid at bodies.crank.mass = 0"),
    (_sweep(kind="tune"), "expected one of 'sweep'"),
    (_sweep(model="no-such-model"), "neither a model file"),
    (_sweep(operation="open"), "no operation named 'open'"),
    (_sweep(optimize={"objective": "closed"}), "table [optimize] belongs to kind 'optimize'"),
    (_sweep(simulation={"integrator": "rk4"}), "unknown key(s) integrator"),
    (_sweep(simulation={"friction": "sticky"}), "expected one of 'coupled'"),
    (_sweep(schema_version=2), "schema_version 2 is not supported"),
    ({"kind": "optimize", "model": "fourbar-toggle",
      "variables": [{"path": "springs.drive.stiffness", "lower": 600, "upper": 900}],
      "optimize": {"objective": "energy_released_J"}}, "the start 500 lies outside the bounds"),
    ({"kind": "optimize", "model": "fourbar-toggle",
      "variables": [{"path": "springs.drive.stiffness", "lower": 100, "upper": 900}],
      "optimize": {"objective": "energy_released_J",
                   "constraints": [{"response": "t_final_s", "max": "3 kg"}]}},
     "has units of [mass] but a time is expected"),
    ({"kind": "optimize", "model": "fourbar-toggle",
      "variables": [{"path": "springs.drive.stiffness", "lower": 100, "upper": 900}],
      "optimize": {"objective": "energy_released_J", "method": "newton"}},
     "expected one of 'SLSQP'"),
    ({"kind": "minimum-energy", "model": "fourbar-toggle"}, "the model has no closing spring"),
    ({"kind": "minimum-energy", "model": "fourbar-toggle",
      "minimum_energy": {"springs": ["drive"]}}, "is defined by free_length, not preload"),
    ({"kind": "minimum-energy", "model": "fourbar-toggle",
      "minimum_energy": {"springs": ["drive"], "mode": "stiffness", "lower": 1.0,
                         "upper": 0.5}}, "0 < lower < upper"),
    ({"kind": "minimum-energy", "model": "fourbar-toggle",
      "variables": [{"path": "joints.A.mu"}]}, "has no [[variables]]"),
    ({"kind": "montecarlo", "model": "fourbar-toggle", "montecarlo": {"n": 10},
      "variables": [{"path": "joints.A.mu", "distribution": "normal"}]}, "needs sd"),
    ({"kind": "montecarlo", "model": "fourbar-toggle", "montecarlo": {"n": 10},
      "variables": [{"path": "joints.A.mu", "distribution": "normal", "sd": 0.01,
                     "lower": 0}]}, "do not apply to a normal distribution"),
    ({"kind": "montecarlo", "model": "fourbar-toggle", "montecarlo": {"n": 0},
      "variables": [{"path": "joints.A.mu", "distribution": "uniform", "lower": 0.1,
                     "upper": 0.2}]}, "expected a whole number >= 1"),
    ({"kind": "montecarlo", "model": "fourbar-toggle", "montecarlo": {"n": 10}},
     "needs [[variables]] with distributions"),
])
def test_bad_study_files_give_clear_errors(data: dict[str, Any], message: str) -> None:
    with pytest.raises(StudyError) as info:
        study_from_dict(data)
    assert message in str(info.value)


def test_errors_name_the_file_and_table(tmp_path: Path) -> None:
    p = tmp_path / "bad.toml"
    p.write_text('kind = "sweep"\nmodel = "fourbar-toggle"\nresponses = ["closed"]\n'
                 '[[variables]]\npath = "joints.A.mu"\nlower = 0.3\nupper = 0.1\n',
                 encoding="utf-8")
    with pytest.raises(StudyError, match=r"bad\.toml: variables\[0\] \(joints\.A\.mu\)"):
        load_study(p)
    p.write_text("kind = ", encoding="utf-8")
    with pytest.raises(StudyError, match="not valid TOML"):
        load_study(p)
    with pytest.raises(StudyError, match="not found"):
        load_study(tmp_path / "missing.toml")


def test_registry_lists_the_provisional_responses() -> None:
    for name in ("closed", "t_final_s", "theta_final", "energy_released_J",
                 "closure_residual_rel", "peak_reaction_N"):
        unit, text = RESPONSES[name]
        assert isinstance(unit, str)
        assert text




def test_scale_closing_energy_modes(load_example_dict: Any) -> None:
    d = load_example_dict("fourbar-toggle")
    d["springs"]["drive"].pop("free_length")
    d["springs"]["drive"].update(preload="4 N", role="closing")
    d["springs"]["extra"] = {"a": "ground.S", "b": "crank.B", "stiffness": "100 N/m",
                             "free_length": "40 mm", "mode": "tension", "role": "closing"}
    m = td.model_from_dict(d)
    with pytest.raises(ModelError, match=r"springs\.extra: is defined by free_length"):
        scale_closing_energy(m, 0.5)
    only = scale_closing_energy(m, 0.5, springs=["drive"])
    assert only.force("drive").preload == pytest.approx(2.0)
    assert only.force("drive").stiffness == 500.0
    st = scale_closing_energy(m, 2.0, "stiffness")
    assert (st.force("drive").stiffness, st.force("extra").stiffness) == (1000.0, 200.0)
    assert st.force("drive").preload == pytest.approx(4.0)
    fo = scale_closing_energy(m, 3.0, "force")
    assert fo.force("drive").preload == pytest.approx(12.0)
    assert fo.force("drive").stiffness == 1500.0
    assert fo.force("extra").free_length == pytest.approx(0.040)
    assert m.force("drive").preload == pytest.approx(4.0)  # the original is untouched
    with pytest.raises(ModelError, match="factor must be a finite number > 0"):
        scale_closing_energy(m, -1.0)
    with pytest.raises(ModelError, match="mode must be one of"):
        scale_closing_energy(m, 1.0, "energy")
    with pytest.raises(ModelError, match="no spring or torsion spring named 'x'"):
        scale_closing_energy(m, 1.0, springs=["x"])
    clamp = td.load_model("toggle-clamp")
    t = scale_closing_energy(clamp, 0.25, "stiffness", springs=["handle_spring"])
    assert t.force("handle_spring").stiffness == pytest.approx(0.125)
    with pytest.raises(ModelError, match=r"torsion_springs\.handle_spring: is defined by "
                                         "free_angle"):
        scale_closing_energy(clamp, 0.5, springs=["handle_spring"])
    assert not math.isnan(t.force("handle_spring").stiffness)


def test_pseudo_variables_scale_after_the_paths(load_example_dict: Any) -> None:
    from toggledyn.design.execute import apply_design

    d = load_example_dict("fourbar-toggle")
    d["springs"]["drive"].pop("free_length")
    d["springs"]["drive"].update(preload="4 N", role="closing")
    m = td.model_from_dict(d)
    v = apply_design(m, {"joints.A.mu": 0.2, "@friction": 1.5, "@relaxation": 0.9,
                         "springs.drive.preload": 5.0, "@closing_energy": 2.0},
                     closing_mode="force")
    assert get_value(v, "joints.A.mu") == pytest.approx(0.3)
    assert get_value(v, "joints.B.mu") == pytest.approx(0.225)
    assert get_value(v, "springs.drive.preload") == pytest.approx(5.0 * 0.9 * 2.0)
    assert get_value(v, "springs.drive.stiffness") == pytest.approx(1000.0)
    with pytest.raises(ModelError, match="unknown pseudo-variable"):
        apply_design(m, {"@wear": 1.0})
