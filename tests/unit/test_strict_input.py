"""Strict input files: one test per class of bad input that used to be misread, crash
or hang (issue 13).  Every case must give a package error naming the element and the
field, what was given and what was expected — quickly, before any simulation."""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import pytest

import toggledyn as td
from toggledyn.design import load_study
from toggledyn.measured import load_curve
from toggledyn.model.units import to_si

Model = dict[str, Any]


def refused(d: Model) -> str:
    """The message of the ModelError that building ``d`` must raise."""
    with pytest.raises(td.ModelError) as exc:
        td.model_from_dict(d)
    return str(exc.value)


# ------------------------------------------------------------------ strict unit strings
@pytest.mark.parametrize(("text", "why"), [
    ("1,5 mm", "decimal point, not comma"),   # was read as 15 mm
    ("2 3 mm", "one number, then one unit"),  # was read as 6 mm
    ("mm", "one number followed by one unit"),  # was read as 1 mm
    ("1_5 mm", "not a unit"),                 # float() reads '1_5' as 15
    ("500 N//m", "not a unit"),               # pint reads it as 500 N/m
    ("nan mm", "one number"),
])
def test_unit_string_ambiguities_are_refused(fourbar_dict: Model, text: str, why: str) -> None:
    fourbar_dict["bodies"]["crank"]["points"]["B"][0] = text
    msg = refused(fourbar_dict)
    assert "bodies.crank.points.B[0]" in msg
    assert repr(text) in msg
    assert why in msg
    assert "length such as '35 mm'" in msg


def test_bare_unit_for_mass(fourbar_dict: Model) -> None:
    fourbar_dict["bodies"]["rocker"]["mass"] = "g"
    msg = refused(fourbar_dict)
    assert "bodies.rocker.mass" in msg
    assert "'g'" in msg
    assert "mass such as" in msg


@pytest.mark.parametrize("text", ["30 deg", "0.15 rad", "15 %", "0.2 mm"])
def test_unit_on_a_pure_number_is_refused(fourbar_dict: Model, text: str) -> None:
    """mu = "30 deg" was read as 0.5236 (pint counts degrees as pure numbers)."""
    fourbar_dict["joints"]["A"]["mu"] = text
    msg = refused(fourbar_dict)
    assert "joints.A.mu" in msg
    assert repr(text) in msg


@pytest.mark.parametrize(("text", "dimension"), [("10 Hz", "angular_velocity"),
                                                 ("3 mm*rad", "length"),
                                                 ("2 N*m/rad", "torque")])
def test_angle_units_where_they_do_not_belong(text: str, dimension: str) -> None:
    with pytest.raises(td.UnitError, match="angle unit"):
        to_si(text, dimension, "x.y")


def test_angle_units_that_belong_convert() -> None:
    """Hand values: 120 rpm = 4π rad/s; 1 N*m/deg = 180/π N*m/rad."""
    assert to_si("120 rpm", "angular_velocity", "x") == pytest.approx(4 * math.pi, rel=1e-14)
    assert to_si("1 N*m/deg", "rotational_stiffness", "x") == pytest.approx(180 / math.pi,
                                                                            rel=1e-14)


def test_a_200000_digit_number_is_refused_fast() -> None:
    text = "1" * 200_000 + " mm"
    t0 = time.perf_counter()
    with pytest.raises(td.UnitError) as exc:
        to_si(text, "length", "bodies.crank.cg[0]")
    assert time.perf_counter() - t0 < 0.5
    msg = str(exc.value)
    assert "too long" in msg
    assert len(msg) < 400  # the value is echoed truncated, with its length
    assert "200003 characters" in msg


@pytest.mark.parametrize(("value", "dimension", "text"), [
    ("1e300 m", "length", "plausible range |value| <= 1000 m"),
    (1e300, "mass", "plausible range"),
    ("1e13 N/m", "stiffness", "plausible range |value| <= 1e+12 N/m"),
    (10**400, "length", "plausible range"),
    ("1e-310", "dimensionless", "too small"),
    ("5e-324 mm", "length", "too small"),  # 5e-327 m underflows to 0 in the conversion
])
def test_absurd_magnitudes_are_refused_at_load(value: Any, dimension: str, text: str) -> None:
    with pytest.raises(td.UnitError) as exc:
        to_si(value, dimension, "springs.drive.field")
    assert "springs.drive.field" in str(exc.value)
    assert text in str(exc.value)


# ------------------------------------------------------------------ typed loading
@pytest.mark.parametrize("table", ["bodies", "joints", "springs", "ground", "loads",
                                   "hard_stops"])
def test_a_list_where_a_table_belongs(fourbar_dict: Model, table: str) -> None:
    fourbar_dict[table] = [1, 2]
    msg = refused(fourbar_dict)
    assert msg.startswith(f"{table}: expected a table")
    assert "got list [1, 2]" in msg


def test_a_table_where_a_list_belongs(fourbar_dict: Model) -> None:
    fourbar_dict["operations"] = {"snap": fourbar_dict["operations"][0]}
    assert "operations: expected an array" in refused(fourbar_dict)


def test_a_list_as_a_name(fourbar_dict: Model) -> None:
    fourbar_dict["name"] = ["x"]
    msg = refused(fourbar_dict)
    assert "model.name" in msg
    assert "got list ['x']" in msg


@pytest.mark.parametrize("axis", [[1, True], [1, "0"], [math.nan, 0], [math.inf, 1],
                                  [1, 0, 0]])
def test_prismatic_axis_must_be_two_plain_finite_numbers(axis: list[Any]) -> None:
    """[1, true] was read as [1, 1]."""
    d = _example("slider-crank-toggle")
    d["joints"]["guide"]["axis"] = axis
    msg = refused(d)
    assert "joints.guide.axis" in msg


@pytest.mark.parametrize("direction", [0.5, math.nan, 2, True, "-1"])
def test_stop_direction_is_minus_one_zero_or_one(fourbar_dict: Model, direction: Any) -> None:
    """0.5 was truncated to 0; NaN crashed."""
    fourbar_dict["operations"][0]["stops"][0]["direction"] = direction
    msg = refused(fourbar_dict)
    assert "operations.snap.stops[0].direction" in msg
    assert "-1 (falling), 0 (both) or 1 (rising)" in msg


@pytest.mark.parametrize("terminal", ["no", "false", 0, 1])
def test_terminal_must_be_a_toml_boolean(fourbar_dict: Model, terminal: Any) -> None:
    """"no" was read as true."""
    fourbar_dict["operations"][0]["stops"][0]["terminal"] = terminal
    msg = refused(fourbar_dict)
    assert "operations.snap.stops[0].terminal" in msg
    assert "true or false" in msg


def test_locked_must_be_a_list_of_names(fourbar_dict: Model) -> None:
    """A bare string was split into its letters."""
    fourbar_dict["operations"][0]["locked"] = "crank"
    assert "operations.snap.locked: expected an array" in refused(fourbar_dict)


def test_coincident_ground_pivots_name_the_joint(fourbar_dict: Model) -> None:
    """Used to hang in assembly."""
    fourbar_dict["ground"]["D"] = ["0 mm", "0 mm"]
    msg = refused(fourbar_dict)
    assert msg.startswith("joint D:")
    assert "ground.A (joint A) and ground.D (joint D)" in msg
    assert "coincide" in msg


def test_zero_length_link_names_the_body(fourbar_dict: Model) -> None:
    fourbar_dict["bodies"]["coupler"]["points"]["C"] = ["0 mm", "0 mm"]
    msg = refused(fourbar_dict)
    assert msg.startswith("body coupler: zero-length link")
    assert "coupler.B (joint B) and coupler.C (joint C)" in msg


def test_distinct_assemblies_may_share_a_ground_place() -> None:
    """The slider-crank's pivot O and guide point G coincide legitimately (a pin and a
    guide line), and the bundled breaker loads: only pins of one assembly are checked."""
    for name in td.example_names():
        td.load_model(name)


@pytest.mark.parametrize("mu", [2.0, 1.51, -0.1])
@pytest.mark.parametrize("model", ["slider-crank-toggle", "toggle-clamp"])
def test_friction_coefficient_range(model: str, mu: float) -> None:
    """mu = 2.0 ended in an IndexError inside sample recording: the friction-coupled
    motion is indeterminate there (every step reverses at t = 0); refused at load."""
    d = _example(model)
    name = next(k for k, j in d["joints"].items() if "mu" in j)
    d["joints"][name]["mu"] = mu
    msg = refused(d)
    assert f"joint {name}.mu: mu must lie in [0, 1.5]" in msg


def test_huge_integer_literal_and_deep_nesting(tmp_path: Path) -> None:
    text = td.example_path("fourbar-toggle").read_text("utf-8")
    big = tmp_path / "big.toml"
    big.write_text(text.replace('mass = "60 g"', "mass = " + "9" * 5000), "utf-8")
    with pytest.raises(td.ModelError, match=r"big\.toml: not valid TOML"):
        td.load_model(str(big))
    deep = tmp_path / "deep.toml"
    deep.write_text("gravity = " + "[" * 50_000 + "]" * 50_000 + "\n" + text, "utf-8")
    with pytest.raises(td.ModelError, match=r"deep\.toml"):
        td.load_model(str(deep))


def test_invalid_utf8_names_file_and_byte_offset(tmp_path: Path) -> None:
    raw = td.example_path("fourbar-toggle").read_bytes()
    k = raw.index(b"[ground]")
    bad = tmp_path / "latin1.toml"
    bad.write_bytes(raw[:k] + b"# Stra\xdfe\n" + raw[k:])
    with pytest.raises(td.ModelError) as exc:
        td.load_model(str(bad))
    msg = str(exc.value)
    assert "latin1.toml is not valid UTF-8" in msg
    assert f"byte offset {k + 6}" in msg
    assert "0xdf" in msg


def test_a_directory_as_a_model_file(tmp_path: Path) -> None:
    from toggledyn.model.loader import load_model

    with pytest.raises(td.ModelError, match="is a directory"):
        load_model(tmp_path)


# ------------------------------------------------------------------ study files
def _study(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "s.toml"
    p.write_text('schema_version = 1\nkind = "sweep"\nmodel = "fourbar-toggle"\n'
                 'responses = ["closed"]\n' + text, "utf-8")
    return p


_VAR = ('[[variables]]\npath = "springs.drive.stiffness"\nlower = "400 N/m"\n'
        'upper = "600 N/m"\nn = 3\n')


@pytest.mark.parametrize(("text", "where", "expected"), [
    (_VAR.replace('"400 N/m"', '"4,5 N/m"'), "variables[0]", "decimal point, not comma"),
    (_VAR + "[sampling]\nn = 1000000000000\n", "sampling].n", "at most"),
    (_VAR + '[simulation]\nrtol = 10.0\n', "simulation.rtol", "must lie in"),
    (_VAR + '[simulation]\ndt = "1e-9 s"\n', "simulation.dt", "must lie in"),
    (_VAR.replace('unit', 'x') + 'unit = ""\n', "variables[0]", "needs a display unit"),
    (_VAR.replace("path = ", "path = 'springs.drive.a' #"), "design variable",
     "names no number"),
    (_VAR + 'description = ["x"]\n', "variables[0]", "unknown key"),
])
def test_bad_study_values(tmp_path: Path, text: str, where: str, expected: str) -> None:
    with pytest.raises(td.ModelError) as exc:
        load_study(_study(tmp_path, text))
    assert where in str(exc.value)
    assert expected in str(exc.value)


def test_a_directory_as_a_study(tmp_path: Path) -> None:
    with pytest.raises(td.ModelError, match=r"study file .* is a directory"):
        load_study(tmp_path)


# ------------------------------------------------------------------ measured curves
@pytest.mark.parametrize(("rows", "expected"), [
    ("0,0\n1,nan\n2,3\n", "line 3 column 2 (travel)"),
    ("0,0\n1,1_0\n2,3\n", "line 3 column 2 (travel)"),
    ("0,0\ninf,1\n2,3\n", "line 3 column 1 (time)"),
    ("0,0\n1,5 mm\n2,3\n", "line 3 column 2 (travel)"),
    ("0,0\n1,1,1\n2,3\n", "line 3 has 3 columns"),
    ("0,0\n2,1\n1,3\n", "line 4 has t = 1 s after 2 s"),
    ("0,0\n1,1e300\n2,3\n", "plausible range"),
])
def test_corrupt_curve_rows_are_named(tmp_path: Path, rows: str, expected: str) -> None:
    p = tmp_path / "c.csv"
    p.write_text("t,x\n" + rows, "utf-8")
    with pytest.raises(td.ModelError) as exc:
        load_curve(p)
    assert "measured curve c.csv" in str(exc.value)
    assert expected in str(exc.value)


@pytest.mark.parametrize("header", ["t [ms,x [mm]", "t [],x [mm]", "t [1,5 ms],x [mm]"])
def test_unreadable_curve_header_units(tmp_path: Path, header: str) -> None:
    p = tmp_path / "h.csv"
    p.write_text(header + "\n0,0\n1,1\n2,2\n", "utf-8")
    with pytest.raises(td.ModelError, match="header"):
        load_curve(p)


def test_curve_file_errors(tmp_path: Path) -> None:
    with pytest.raises(td.ModelError, match="is a directory"):
        load_curve(tmp_path)
    p = tmp_path / "bin.csv"
    p.write_bytes(b"t,x\n0,0\n1,\xff\n2,2\n")
    with pytest.raises(td.ModelError,
                       match=r"not valid UTF-8: byte 0xff at byte offset 10 \(line 3\)"):
        load_curve(p)


def _example(name: str) -> Model:
    import tomllib

    return tomllib.loads(td.example_path(name).read_text("utf-8"))


@pytest.mark.skipif(not hasattr(__import__("os"), "mkfifo"), reason="needs named pipes")
def test_a_named_pipe_is_refused_not_waited_on(tmp_path: Path) -> None:
    """Reading a FIFO would block until some process writes to it."""
    import os

    from toggledyn.model.loader import load_model

    fifo = tmp_path / "model.toml"
    os.mkfifo(fifo)
    for load in (load_model, load_curve, load_study):
        with pytest.raises(td.ModelError, match="is not a regular file"):
            load(fifo)


@pytest.mark.parametrize("theta0", [60, "60", -90.0])
def test_a_plain_angle_beyond_a_turn_is_refused(fourbar_dict: Model, theta0: Any) -> None:
    """theta0 = 60 (degrees meant) was read as 60 rad = 3438 deg."""
    fourbar_dict["operations"][0]["theta0"] = theta0
    msg = refused(fourbar_dict)
    assert "operations.snap.theta0" in msg
    assert "read as radians, more than a full turn" in msg
    assert f"'{theta0} deg'" in msg


def test_a_plain_angle_within_a_turn_is_radians(fourbar_dict: Model) -> None:
    fourbar_dict["operations"][0]["theta0"] = 2.0
    assert td.model_from_dict(fourbar_dict).operation().theta0 == 2.0


def test_overlapping_pins_of_one_body_are_refused() -> None:
    """A 400 mm journal on a 40 mm handle (a slip of the unit) ended in an IndexError in
    sample recording: the friction circle covered the whole link."""
    d = _example("slider-crank-toggle")
    d["joints"]["O"]["pin_radius"] = "400 mm"
    msg = refused(d)
    assert msg.startswith("joint B.pin_radius: the pins of joints O and B would overlap")
    assert "400 mm and 3 mm" in msg
    assert "40 mm between handle.O and handle.B" in msg


def test_a_hard_stop_on_an_unknown_channel_is_named_before_its_limit() -> None:
    """The limit used to be read against a guessed (pure-number) dimension first."""
    d = _example("toggle-clamp")
    stop = next(iter(d["hard_stops"]))
    d["hard_stops"][stop]["output"] = "joint.nope.coordinate"
    msg = refused(d)
    assert msg.startswith(f"hard_stops.{stop}.output: unknown output 'joint.nope.coordinate'")
