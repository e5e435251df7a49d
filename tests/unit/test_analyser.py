"""The simulated analyser test report: tolerance windows, calculation points, verdicts.

Synthetic travel curves with known speeds, touch times and rebound check the measuring;
windows set around those known values (one that holds them, one they violate) check the
verdicts; one nominal closing of the reference breaker checks the command line against
physical values the model states (10 mm contact gap, 3 mm wipe).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from toggledyn.breaker.analyser import (
    analyse,
    format_report,
    load_spec,
    parse_tolerances,
    rebound,
    tolerances_of,
)
from toggledyn.breaker.results import BreakerResults, PoleResult
from toggledyn.errors import ModelError, UnitError
from toggledyn.model.elements import Breaker, Pole
from toggledyn.result import Event, SimulationResult

V = 1.0  # m/s, the synthetic closing speed
GAP = 0.010  # m


def _closing_curve(t: np.ndarray, t_touch: float) -> np.ndarray:
    """Travel from open: V·t up to the 10 mm gap at t_touch, then a 0.2 mm overshoot,
    a dip to 9.7 mm (rebound 0.3 mm) and rest at 10 mm."""
    x = np.minimum(V * (t - (t_touch - GAP / V)), GAP)
    x = np.clip(x, 0.0, None)
    after = t > t_touch
    tau = t[after] - t_touch
    bump = np.interp(tau, [0, 1e-3, 3e-3, 5e-3, 1.0], [0, 2e-4, -3e-4, 0, 0])
    x[after] = GAP + bump
    return x


def _synthetic_closing(t_touch: tuple[float, float] = (0.010, 0.011)
                       ) -> tuple[BreakerResults, SimulationResult, Breaker]:
    t = np.linspace(0.0, 0.030, 3001)
    channels = {f"joint.g{k}.coordinate": _closing_curve(t, tt) for k, tt in enumerate(t_touch)}
    events = tuple(Event("touch", f"f{k}", tt, 0.0, 0.0) for k, tt in enumerate(t_touch))
    z = np.zeros_like(t)
    r = SimulationResult(t, z, z, z, channels, events, True, "", "t_end", operation="close")
    br = Breaker(tuple(Pole(f"p{k}", f"joint.g{k}.coordinate", f"f{k}")
                       for k in range(len(t_touch))), closing="close")
    poles = tuple(PoleResult(f"p{k}", touch_time_s=tt, touch_speed_m_s=V, average_speed_m_s=V,
                             wipe_m=0.003, contact_force_N=1500.0, overtravel_m=2e-4,
                             bounce_count=1, bounce_duration_s=1e-3, closed_at_end=True)
                  for k, tt in enumerate(t_touch))
    b = BreakerResults("close", "closing", "t_end", True, True, poles,
                       closing_time_s=max(t_touch), pole_spread_s=max(t_touch) - min(t_touch),
                       time_to_latched_s=0.02)
    return b, r, br


def _spec(closing: dict) -> object:
    return parse_tolerances({"closing": closing})


def test_calculation_point_speeds_match_the_known_speed() -> None:
    b, r, br = _synthetic_closing()
    spec = _spec({"speeds": [
        {"name": "travel points", "from": "2 mm", "to": "8 mm", "min": "0.99 m/s",
         "max": "1.01 m/s"},
        {"name": "6 mm before touch", "from": {"event": "touch", "travel": "-6 mm"},
         "to": "touch", "min": "0.99 m/s", "max": "1.01 m/s"},
        {"name": "2 ms before touch", "from": {"event": "touch", "offset": "-2 ms"},
         "to": {"event": "touch"}, "min": "0.99 m/s", "max": "1.01 m/s"},
        {"name": "times", "from": "3 ms", "to": "5 ms", "min": "0.99 m/s", "max": "1.01 m/s"},
        # pole p0 is at 5 mm at 5 ms and 0.2 mm past the gap 1 ms after touch at 10 ms
        {"name": "across touch", "from": "5 ms", "to": "11 ms", "min": "0.80 m/s",
         "max": "0.90 m/s"}]})
    rep = analyse(spec, b, r, br, {"p0": 0.0, "p1": 0.0})
    by = {c.quantity: c for c in rep.checks}
    for name in ("travel points", "6 mm before touch", "2 ms before touch"):
        for v in by[name].poles.values():
            assert v == pytest.approx(V, rel=2e-3)
    (ta, sa), (tb, sb) = by["6 mm before touch"].points["p0"]
    assert (ta, sa, tb, sb) == pytest.approx((0.004, 0.004, 0.010, 0.010), abs=1e-9)
    assert by["across touch"].poles["p0"] == pytest.approx((GAP + 2e-4 - 0.005) / 0.006,
                                                           rel=2e-3)
    # pole p1 starts 1 ms later: between 5 and 11 ms it travels 6 mm in 6 ms
    assert by["across touch"].poles["p1"] == pytest.approx(1.0, rel=2e-3)
    assert by["across touch"].pole_passed == {"p0": True, "p1": False}
    assert not by["across touch"].passed
    assert all(by[n].passed for n in ("travel points", "6 mm before touch", "times"))


def test_stroke_rebound_and_timing_against_windows() -> None:
    b, r, br = _synthetic_closing()
    ok = _spec({"closing_time": {"min": "9.5 ms", "max": "11.5 ms"},
                "pole_spread": {"max": "1.5 ms"}, "stroke": ["9.9 mm", "10.1 mm"],
                "rebound": {"min": "0.29 mm", "max": "0.31 mm"}, "bounce_count": [1, 1]})
    rep = analyse(ok, b, r, br, {"p0": 0.0, "p1": 0.0})
    assert rep.passed, "\n".join(format_report(rep))
    by = {c.quantity: c for c in rep.checks}
    assert by["closing_time"].poles == {"p0": 0.010, "p1": 0.011}
    assert by["rebound"].value == pytest.approx(3e-4, rel=1e-6)
    # the windows the known values violate
    bad = _spec({"closing_time": {"max": "10.5 ms"}, "pole_spread": {"max": "0.5 ms"},
                 "stroke": {"min": "10.5 mm"}, "rebound": {"max": "0.2 mm"},
                 "bounce_count": {"max": 0}})
    rep = analyse(bad, b, r, br, {"p0": 0.0, "p1": 0.0})
    by = {c.quantity: c for c in rep.checks}
    assert not rep.passed
    assert [c.quantity for c in rep.checks if c.passed] == []
    # per pole: p0 touches at 10 ms (inside max 10.5 ms), p1 at 11 ms (outside)
    assert by["closing_time"].pole_passed == {"p0": True, "p1": False}
    assert rep.pole_passed == {"p0": False, "p1": False}
    text = "\n".join(format_report(rep))
    assert "verdict: FAIL" in text
    assert "11.000 ✗" in text
    d = json.loads(json.dumps(rep.as_dict()))
    assert d["passed"] is False
    assert d["checks"][0]["max"] == pytest.approx(0.0105)


def test_opening_travel_is_measured_from_the_closed_position() -> None:
    t = np.linspace(0.0, 0.02, 2001)
    # closed at 10 mm, opens at 2 m/s from t = 1 ms, overshoots 1 mm past open at 7 ms,
    # rests at 0 mm after coming back 0.5 mm towards closed (rebound 0.5 mm)
    x = np.interp(t, [0, 1e-3, 6e-3, 7e-3, 9e-3, 12e-3, 1], [GAP, GAP, 0, -1e-3, 5e-4, 0, 0])
    ev = (Event("separation", "f0", 1e-3, 0.0, 0.0),)
    z = np.zeros_like(t)
    r = SimulationResult(t, z, z, z, {"joint.g0.coordinate": x}, ev, True, "", "t_end",
                         operation="open")
    br = Breaker((Pole("p0", "joint.g0.coordinate", "f0"),), opening="open")
    b = BreakerResults("open", "opening", "t_end", False, False,
                       (PoleResult("p0", separation_time_s=1e-3, overtravel_m=1e-3),),
                       opening_time_s=1e-3, pole_spread_s=0.0)
    spec = parse_tolerances({"opening": {
        "stroke": ["9.9 mm", "10.1 mm"], "rebound": ["0.49 mm", "0.51 mm"],
        "speeds": [{"name": "first 4 mm", "from": "separation",
                    "to": {"event": "separation", "travel": "4 mm"},
                    "min": "1.99 m/s", "max": "2.01 m/s"}]}})
    rep = analyse(spec, b, r, br, {"p0": 0.0})
    assert rep.passed, "\n".join(format_report(rep))
    with pytest.raises(ModelError, match="no \\[closing\\] windows"):
        analyse(spec, *_synthetic_closing()[:1], r, br, {"p0": 0.0})


def test_rebound_definition() -> None:
    assert rebound(np.array([0.0, 5.0, 10.0, 10.2, 9.5, 10.0])) == pytest.approx(0.5)
    assert rebound(np.array([0.0, 5.0, 10.0, 10.0])) == 0.0


@pytest.mark.parametrize(("table", "match", "exc"), [
    ({"closing": {"closing_tme": ["1 ms", "2 ms"]}}, r"closing\.closing_tme: unknown quantity "
     r"'closing_tme' .*known: closing_time", ModelError),
    ({"closing": {"closing_time": {"min": "30 ms", "max": "20 ms"}}},
     r"closing\.closing_time: min '30 ms' is above max '20 ms'", ModelError),
    ({"closing": {"closing_time": {"max": "20 mm"}}},
     r"closing\.closing_time\.max: '20 mm' has units of \[length\] but a time", UnitError),
    ({"closing": {"closing_time": "20 ms"}}, r"closing\.closing_time: a window is \[min, max\]",
     ModelError),
    ({"closing": {"closing_time": ["1 ms", "2 ms", "3 ms"]}}, r"a window is \[min, max\]",
     ModelError),
    ({"closing": {"wipe": {"low": "1 mm"}}}, r"closing\.wipe: unknown key\(s\) low", ModelError),
    ({"closing": {"speeds": [{"from": "2 mm", "min": "1 m/s"}]}},
     r"speeds\[0\]: missing calculation point 'to'", ModelError),
    ({"closing": {"speeds": [{"from": "2 kg", "to": "8 mm"}]}},
     r"speeds\[0\]\.from: '2 kg' is neither a travel", UnitError),
    ({"closing": {"speeds": [{"from": {"event": "latch"}, "to": "8 mm"}]}},
     r"speeds\[0\]\.from\.event: event 'latch' is not one of touch, separation", ModelError),
    ({"closing": {"speeds": [{"from": "2 mm", "to": "8 mm", "max": "2 mm"}]}},
     r"speeds\[0\]\.max: '2 mm' has units of \[length\] but a velocity", UnitError),
    ({"closing": {"opening_time": {"max": "5 ms"}}}, "unknown quantity 'opening_time' for the "
     "closing operation", ModelError),
    ({"clossing": {}}, r"unknown key\(s\) clossing", ModelError),
    ({}, r"no windows: add a \[closing\] or \[opening\] table", ModelError),
])
def test_bad_tolerance_tables_name_the_field(table: dict, match: str, exc: type) -> None:
    with pytest.raises(exc, match=match):
        parse_tolerances(table)


def test_model_table_and_spec_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import toggledyn as td

    text = td.example_path("vacuum-breaker").read_text(encoding="utf-8")
    good = tmp_path / "vb.toml"
    good.write_text(text + '\n[breaker.tolerances.closing]\nwipe = ["2.5 mm", "3.5 mm"]\n',
                    encoding="utf-8")
    mech = td.load_model(good)
    tol = mech.breaker.tolerances
    assert tol.closing.windows["wipe"].min == pytest.approx(0.0025)
    assert tol.opening is None
    assert tolerances_of(mech) is tol  # the model's windows unless a spec is given
    assert tolerances_of(mech, "vacuum-breaker").opening is not None
    assert tolerances_of(td.load_model("vacuum-breaker")) is None
    bad = tmp_path / "bad.toml"
    bad.write_text(text + '\n[breaker.tolerances.closing]\nwipe = ["3.5 mm", "2.5 mm"]\n',
                   encoding="utf-8")
    with pytest.raises(ModelError, match=r"breaker\.tolerances\.closing\.wipe: min"):
        td.load_model(bad)
    spec = tmp_path / "spec.toml"
    spec.write_text('[opening]\nopening_time = { max = "5 kg" }\n', encoding="utf-8")
    with pytest.raises(UnitError, match=r"spec\.toml: opening\.opening_time\.max"):
        load_spec(spec)
    from toggledyn.cli import main

    spec.write_text('[opening]\nopening_time = { max = "5 ms" }\n', encoding="utf-8")
    assert main(["close", "vacuum-breaker", "--spec", str(spec)]) == 2  # before simulating
    assert "the spec has no [closing] windows" in capsys.readouterr().err
    with pytest.raises(ModelError, match="neither a file nor a bundled spec"):
        load_spec("no-such-spec")
    bundled = load_spec("vacuum-breaker")
    assert bundled.closing is not None
    assert bundled.opening is not None


@pytest.fixture
def tight_json(tmp_path: Path, reuse_nominal_breaker_close: None) -> dict:
    """``close --json`` of the reference breaker (its nominal closing simulated once per
    session, no dynamic margin) against windows
    set around the model's stated 10 mm contact gap and 3 mm wipe, and one the closing
    time violates (10 mm at about 1 m/s cannot close within 5 ms)."""
    import contextlib
    import io

    from toggledyn.cli import main

    spec = tmp_path / "tight.toml"
    spec.write_text("""
[closing]
stroke = ["9.9 mm", "10.1 mm"]
wipe = ["2.9 mm", "3.1 mm"]
closing_time = { max = "5 ms" }
[[closing.speeds]]
name = "2-8 mm"
from = "2 mm"
to = "8 mm"
min = "0.1 m/s"
""", encoding="utf-8")
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["close", "vacuum-breaker", "--no-margin", "--json", "--spec",
                     str(spec)]) == 0
    return json.loads(out.getvalue())


def test_close_json_has_the_analyser_report(tight_json: dict) -> None:
    a = tight_json["analyser"]
    by = {c["quantity"]: c for c in a["checks"]}
    assert by["stroke"]["passed"]
    assert by["wipe"]["passed"]
    assert not by["closing_time"]["passed"]
    assert by["closing_time"]["value"] == tight_json["closing_time_s"]
    assert a["passed"] is False
    assert set(a["pole_passed"]) == {"pole1", "pole2", "pole3"}
    # the calculation-point speed over 2–8 mm and the breaker's own average speed over
    # the model's closing window (2–8 mm) are two computations of one number
    assert tight_json["window_m"] == [0.002, 0.008]
    for pole in tight_json["poles"]:
        assert by["2-8 mm"]["poles"][pole["name"]] == pytest.approx(
            pole["average_speed_m_s"], rel=1e-3)
    assert not math.isnan(by["2-8 mm"]["value"])
