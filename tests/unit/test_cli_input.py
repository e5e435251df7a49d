"""The command line against bad input: every option is checked before any work (a clear
one-line error, exit status 2, no simulation started), units are accepted where model
files take them, ``--json`` is strict JSON, user strings are escaped where they leave
the package, and a missing optional dependency names its extra.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import pytest

import toggledyn
from toggledyn.cli import main
from toggledyn.errors import MissingExtraError
from toggledyn.text import dumps_json, escape_mathtext, for_terminal, safe_filename, shorten


@pytest.fixture
def no_simulation(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fail the test if a simulation starts: the checks must come first."""

    def forbidden(*a: Any, **k: Any) -> Any:
        raise AssertionError("a simulation started before the options were checked")

    import toggledyn.dynamics.coupled as coupled
    import toggledyn.dynamics.inverse as inverse

    monkeypatch.setattr(toggledyn, "simulate", forbidden)
    monkeypatch.setattr(coupled, "simulate_coupled", forbidden)
    monkeypatch.setattr(inverse, "quasi_static_torque", forbidden)


def _error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """Run ``argv``; assert exit 2, nothing on stdout, one line on stderr; return it."""
    assert main(argv) == 2
    cap = capsys.readouterr()
    assert cap.out == ""
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1, cap.err
    assert "Traceback" not in cap.err
    assert lines[0].startswith("toggledyn")
    assert "error:" in lines[0]
    return lines[0]


def _strict(text: str) -> Any:
    def bad(c: str) -> Any:
        raise AssertionError(f"non-strict JSON constant {c}")

    return json.loads(text, parse_constant=bad)


@pytest.mark.usefixtures("no_simulation")
@pytest.mark.parametrize(("argv", "expect"), [
    (["run", "fourbar-toggle", "--rtol", "10"], "--rtol: expected a tolerance at least "
                                                "2.22045e-14 and at most 0.1, got '10'"),
    (["run", "fourbar-toggle", "--rtol", "-1"], "--rtol"),
    (["run", "fourbar-toggle", "--rtol", "1e-14"], "at least 2.22045e-14"),
    (["run", "fourbar-toggle", "--rtol", "nan"], "expected a finite number, got 'nan'"),
    (["run", "fourbar-toggle", "--atol", "0"], "--atol"),
    (["run", "fourbar-toggle", "--method", "rk4", "--dt", "inf"],
     "--dt: expected a finite time, got 'inf'"),
    (["run", "fourbar-toggle", "--method", "rk4", "--dt", "-1ms"], "--dt"),
    (["run", "fourbar-toggle", "--method", "rk4", "--dt", "3 kg"], "expected a time such as"),
    (["run", "fourbar-toggle", "--method", "rk4", "--dt", "1e-9"],
     "--dt 1 ns makes 100,000,000 RK4 steps over the 100 ms run"),
    (["run", "fourbar-toggle", "--method", "rk4", "--dt", "50ms"], "only 2 RK4 steps"),
    (["run", "fourbar-toggle", "--dt", "1ms"], "--dt is the step of --method rk4"),
    (["close", "vacuum-breaker", "--friction", "lagged"], "needs the fixed-step integrator"),
    (["close", "vacuum-breaker", "--method", "rk4", "--rtol", "1e-6"],
     "--method rk4 takes a fixed step"),
    (["close", "vacuum-breaker", "--method", "rk4", "--max-step", "1ms"],
     "--method rk4 takes a fixed step"),
    (["open", "vacuum-breaker", "--method", "rk4", "--t-out", "0:1ms:10ms"],
     "--method rk4 takes a fixed step"),
    (["close", "vacuum-breaker", "--dt", "10us"], "--dt is the step of --method rk4"),
    (["close", "vacuum-breaker", "--method", "rk4", "--trip-at", "10ms"],
     "leave out --method rk4"),
    (["close", "vacuum-breaker", "--method", "rk4", "--engine", "coupled"],
     "the coupled engine is adaptive"),
    (["sequence", "vacuum-breaker", "O-C", "--friction", "lagged"], "invalid choice"),
    (["run", "fourbar-toggle", "--method", "rk4", "--rtol", "1e-6"],
     "--rtol / --atol / --max-step / --t-out set the adaptive integrator"),
    (["run", "fourbar-toggle", "--friction", "lagged"], "needs the fixed-step integrator"),
    (["run", "vacuum-breaker", "--method", "rk4", "--engine", "exact"],
     "whose exact engine (the coupled one) is adaptive"),
    (["run", "fourbar-toggle", "--method", "rk4", "--engine", "coupled"],
     "the coupled engine is adaptive"),
    (["run", "fourbar-toggle", "--t-end", "0"], "--t-end: expected a time at least 1 ns"),
    (["run", "fourbar-toggle", "--t-end", "ms"], "one number and a unit"),
    (["run", "fourbar-toggle", "--t-end", "1 2 3 ms"], "one number and a unit"),
    (["run", "fourbar-toggle", "--t-end", "1e300"], "at most 10 s"),
    (["run", "fourbar-toggle", "--t-end", "x" * 5000], "more characters"),
    (["run", "fourbar-toggle", "--align-time", "3"], "--align-time applies to a comparison"),
    (["run", "fourbar-toggle", "--measured", "no-such-curve.csv"], "no such file"),
    (["run", "fourbar-toggle", "--csv", "x" * 300], "--csv 'xxx"),
    (["run", "fourbar-toggle", "--operation", " "], "--operation: expected an operation name"),
    (["torque", "fourbar-toggle", "--n", "0"], "--n: expected a number of positions at "
                                               "least 2 and at most 10001, got '0'"),
    (["torque", "fourbar-toggle", "--n", "1e9"], "--n"),
    (["torque", "fourbar-toggle", "--from", "1e9"], "--from 1e9: 1000000000.0000 deg is "
                                                    "more than 360.0000 deg from the "
                                                    "operation's start 120.0000 deg"),
    (["torque", "fourbar-toggle", "--from", "2 mm"], "--from: the drive turns"),
    (["torque", "fourbar-toggle", "--from", "120", "--to", "120 deg"], "--to equals"),
    (["torque", "fourbar-toggle", "--to", "inf"], "finite"),
    (["close", "vacuum-breaker", "--margin-tol", "0"], "--margin-tol"),
    (["sequence", "vacuum-breaker", "O-C", "--plot", "p"], "unrecognized arguments"),
    (["study", "study.toml", "--workers", "0"], "--workers: expected a number of workers"),
    (["study", "study.toml", "--limit", "-3"], "--limit"),
    (["validate", "fourbar-toggle", "--step", "1e-12"], "--step"),
    (["validate", "fourbar-toggle", "--step", "1e-7", "--t-end", "5"], "Exudyn steps"),
])
def test_bad_options_are_one_line_before_any_work(argv: list[str], expect: str,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    line = _error(argv, capsys)
    assert expect in line
    assert len(line) < 700
    assert "RK4(" not in line
    assert "restart=True" not in line


@pytest.mark.usefixtures("no_simulation")
def test_outputs_and_inputs_are_checked_before_simulating(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    afile = tmp_path / "a.txt"
    afile.write_text("x")
    assert "is a folder" in _error(["run", "fourbar-toggle", "--csv", str(tmp_path)], capsys)
    assert "is a file, not a folder" in _error(
        ["run", "fourbar-toggle", "--csv", str(afile / "out.csv")], capsys)
    assert "cannot write the format 'txt'" in _error(
        ["run", "fourbar-toggle", "--plot", str(tmp_path / "p.txt")], capsys)
    assert "cannot write into" in _error(
        ["run", "fourbar-toggle", "--plot", "/proc/no/p.png"], capsys)
    assert "is a file; give a folder" in _error(
        ["close", "vacuum-breaker", "--plot", str(afile)], capsys)
    assert "--measured" in _error(["run", "fourbar-toggle", "--measured", str(tmp_path)],
                                  capsys)
    assert "is a folder; give a study file" in _error(["study", str(tmp_path)], capsys)
    assert "--store" in _error(["study", str(afile), "--store", str(tmp_path)], capsys)
    assert "expected a Dask scheduler address" in _error(
        ["study", str(afile), "--scheduler", "not an address"], capsys)
    assert list(tmp_path.iterdir()) == [afile]  # nothing written


def test_missing_extras_name_the_extra(monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str],
                                       no_simulation: None) -> None:
    import importlib.util

    import toggledyn.extras as extras

    real = importlib.util.find_spec
    gone = {"matplotlib", "pandas", "distributed"}
    monkeypatch.setattr(extras.importlib.util, "find_spec",
                        lambda name, *a: None if name in gone else real(name, *a))
    line = _error(["run", "fourbar-toggle", "--plot", str(tmp_path / "m.png")], capsys)
    assert line == ('toggledyn: error: --plot needs matplotlib, which is not installed: '
                    'pip install "toggledyn[plot]"')
    study = tmp_path / "s.toml"
    study.write_text("kind = 'sweep'\n")
    assert 'pip install "toggledyn[cluster]"' in _error(
        ["study", str(study), "--scheduler", "tcp://127.0.0.1:8786"], capsys)
    monkeypatch.undo()  # a result to export, then pandas gone again
    res = toggledyn.simulate(toggledyn.load_model("fourbar-toggle"), t_end=1e-4)
    monkeypatch.setattr(extras.importlib.util, "find_spec",
                        lambda name, *a: None if name in gone else real(name, *a))
    with pytest.raises(MissingExtraError, match=r'to_dataframe\(\) needs pandas.*'
                                                r'toggledyn\[data\]'):
        res.to_dataframe()
    res.to_csv(str(tmp_path / "no-pandas.csv"))  # CSV needs no pandas
    header = (tmp_path / "no-pandas.csv").read_text().splitlines()[0].split(",")
    assert header[:4] == ["t [s]", "theta [rad]", "omega [rad/s]", "alpha [rad/s²]"]


def test_units_rtol_atol_and_strict_json(capsys: pytest.CaptureFixture[str]) -> None:
    """``--t-end 2 ms`` (two words) and ``--rtol/--atol`` are used as given and
    reported; the JSON parses strictly, with the unlimited max_step as null."""
    assert main(["run", "fourbar-toggle", "--t-end", "2", "ms", "--rtol", "1e-8", "--atol",
                 "1e-10", "--json"]) == 0
    d = _strict(capsys.readouterr().out)
    assert d["t_end_s"] == pytest.approx(0.002, abs=1e-15)
    assert (d["settings"]["rtol"], d["settings"]["atol"]) == (1e-8, 1e-10)
    assert d["settings"]["max_step"] is None
    assert main(["run", "fourbar-toggle", "--t-end", "2ms", "--rtol", "1e-7"]) == 0
    out = capsys.readouterr().out
    # the compiled engine runs it (its Dormand–Prince 5(4) kernel at the options' tolerances)
    assert "integrator kernel-dopri5 (rtol 1.0e-07, atol 1.0e-09)" in out
    assert "engine     tabulated (provider table)" in out
    assert main(["run", "fourbar-toggle", "--method", "rk4", "--dt", "100us", "--t-end",
                 "2 ms", "--json"]) == 0
    d = _strict(capsys.readouterr().out)
    assert d["settings"]["dt"] == pytest.approx(1e-4)
    assert d["t_end_s"] == pytest.approx(0.002, abs=1e-12)
    assert main(["torque", "fourbar-toggle", "--from", "2.0 rad", "--to", "100", "--n", "3",
                 "--json"]) == 0
    d = _strict(capsys.readouterr().out)
    assert d["theta"][0] == pytest.approx(2.0)
    assert d["theta"][-1] == pytest.approx(1.7453292519943295)
    assert main(["examples", "--json"]) == 0
    assert {e["name"] for e in _strict(capsys.readouterr().out)} >= {"fourbar-toggle"}


def test_energy_books_of_a_nanosecond_run(capsys: pytest.CaptureFixture[str]) -> None:
    """A run 5 ns long converts almost nothing: its books' relative residual is the
    round-off of the energy held, not a number of order 1."""
    for model in ("fourbar-toggle", "slider-crank-toggle"):
        assert main(["run", model, "--t-end", "5ns", "--json"]) == 0
        d = _strict(capsys.readouterr().out)
        assert d["t_end_s"] == pytest.approx(5e-9)
        assert d["closure_residual_rel"] < 1e-6
        assert d["ledger"]["closure_residual_rel"] < 1e-6


def test_dumps_json_never_writes_nan_or_infinity() -> None:
    import numpy as np

    text = dumps_json({"a": float("inf"), "b": [np.float64("nan"), np.arange(2)],
                       "c": (1.5, -float("inf")), "d": np.int64(3)})
    assert _strict(text) == {"a": None, "b": [None, [0, 1]], "c": [1.5, None], "d": 3}


@pytest.mark.parametrize(("name", "safe"), [
    ("../../x", "x"), ("/etc/passwd", "etc_passwd"), ("..", "untitled"),
    ("a b\x1b[2J", "a_b_2J"), ("Ümlaut-ok.v2", "Umlaut-ok.v2"), ("", "untitled"),
    ("x" * 500, "x" * 100)])
def test_safe_filename(name: str, safe: str) -> None:
    assert safe_filename(name) == safe


def test_terminal_mathtext_and_echo_helpers() -> None:
    assert for_terminal("a\x1b[31mb\x07\n") == "a\\x1b[31mb\\x07\n"
    assert for_terminal("rtl\u202eevil") == "rtl\\u202eevil"
    assert escape_mathtext("cost $5 and $x^$") == r"cost \$5 and \$x^\$"
    long = shorten("n" * 1_000_000)
    assert len(long) < 100
    assert long.endswith("(999944 more characters)")


def test_hostile_names_reach_no_file_outside_the_plot_folder_and_no_terminal(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from toggledyn.design.study import run_study, study_from_dict
    from toggledyn.report.plots import plot_motion, save
    from toggledyn.report.study_plots import save_study_plots

    study = study_from_dict({
        "kind": "sweep", "model": "fourbar-toggle", "responses": ["y"],
        "variables": [{"path": "joints.A.mu", "lower": 0.1, "upper": 0.2, "n": 2}]},
        registry={"y": ("", "response")})
    study = dataclasses.replace(study, name="../../$x$ \x1b[2J")
    res = run_study(study, evaluator=lambda d: {"y": d["joints.A.mu"] ** 2}, workers=1)
    out = tmp_path / "plots" / "deep"
    files = save_study_plots(res, out)
    assert files
    for f in files:
        assert f.parent == out
        assert f.read_bytes()[:4] == b"\x89PNG"
    assert sorted(p.name for p in tmp_path.rglob("*") if p.is_file()) == sorted(
        f.name for f in files)
    sim = toggledyn.simulate(toggledyn.load_model("fourbar-toggle"), t_end=1e-4)
    save(plot_motion(dataclasses.replace(sim, model="cost $5 and $x^$")),
         str(tmp_path / "dollar.png"))  # mathtext would fail on this title
    assert (tmp_path / "dollar.png").stat().st_size > 1000
    model = tmp_path / "evil.toml"
    text = (Path(toggledyn.__file__).parent / "examples" / "fourbar-toggle.toml").read_text()
    evil = 'name = "bell\\u0007 clear\\u001b[2J"'
    model.write_text(text.replace('name = "fourbar-toggle"', evil, 1), encoding="utf-8")
    code = main(["run", str(model), "--t-end", "1ms"])
    cap = capsys.readouterr()
    assert "\x1b" not in cap.out + cap.err
    assert "\x07" not in cap.out + cap.err
    # the loader may refuse such a name (one clean line) or keep it (printed escaped)
    assert ("bell\\x07 clear\\x1b[2J" in cap.out) if code == 0 else (
        code == 2 and cap.err.startswith("toggledyn: error:"))


def test_a_huge_value_is_echoed_short(capsys: pytest.CaptureFixture[str]) -> None:
    line = _error(["run", "m" * 100_000 + ".toml"], capsys)
    assert len(line) < 700
    assert "more characters" in line


@pytest.mark.parametrize("unit", ["", " s"])
def test_align_time_is_ms_or_a_unit(unit: str, tmp_path: Path,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    """A measured curve recorded 2 ms late: ``--align-time`` of the stop event, a plain
    number (ms, as documented) or with a unit (``s``), lines it up with the simulation;
    with ``--align release`` the option would be ignored, so it is an error."""
    import numpy as np

    res = toggledyn.simulate(toggledyn.load_model("fourbar-toggle"), friction="off")
    stop = next(e for e in res.events if e.kind == "stop")
    t = np.linspace(0.0, res.t[-1], 40)
    y = np.degrees(np.interp(t, res.t, res.channels["body.rocker.angle"]))
    curve = tmp_path / "c.csv"
    curve.write_text("t [ms],angle [deg]\n" + "\n".join(
        f"{float(ti + 0.002) * 1e3!r},{float(yi)!r}" for ti, yi in zip(t, y, strict=True))
        + "\n")
    at = (stop.t + 0.002) * (1.0 if unit == " s" else 1e3)
    argv = ["run", "fourbar-toggle", "--friction", "off", "--json", "--measured", str(curve),
            "--align-time", f"{at!r}{unit}"]
    assert main([*argv, "--align", stop.name]) == 0
    m = _strict(capsys.readouterr().out)["measured"]
    assert m["shift_s"] == pytest.approx(-0.002, abs=1e-12)
    assert m["max_abs"] < 1e-9
    assert "--align-time is the time of the --align event" in _error(argv, capsys)
