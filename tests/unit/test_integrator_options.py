"""Integrator options where users look for them (issue 12, part 4): ``--atol``,
``--max-step``, ``--t-out`` on the simulating commands, the same keywords in
``toggledyn.simulate`` and in a model file's ``[[operations]]`` table; the result's
settings are the ones the integrator used, and a tolerance scipy would silently change
is refused."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pytest

import toggledyn as td
from toggledyn.cli import main
from toggledyn.errors import ModelError
from toggledyn.model.integration import RTOL_MIN, parse_times
from toggledyn.model.loader import model_from_dict


def test_output_time_forms() -> None:
    """start:step:stop with and without units, comma lists and lists give the same
    grid; bad grids are refused naming the field."""
    a = parse_times("0:0.001:0.03", "t_out")
    b = parse_times("0:1ms:30ms", "t_out")
    assert len(a) == 31
    assert a[-1] == 0.03
    assert a[1] == pytest.approx(1e-3, rel=1e-15)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-18)
    assert parse_times("0, 5 ms, 12ms", "t_out") == pytest.approx((0.0, 5e-3, 12e-3))
    assert parse_times(["0 ms", 0.002], "t_out") == pytest.approx((0.0, 2e-3))
    assert parse_times("0:4ms:10ms", "x")[-1] == pytest.approx(0.010)  # stop kept
    for bad, why in (("0:0:1", "step"), ("5ms,2ms", "increase"), ("0:1ms", "start:step"),
                     ("-1ms,2ms", ">= 0"), ("0,,1", "expected times"), ("0:1kg:3", "t_out")):
        with pytest.raises(ModelError, match=why):
            parse_times(bad, "t_out")


def test_api_output_times_max_step_and_settings() -> None:
    """Exact output times; the run ends at the last one; max_step bounds the steps
    (DOP853 takes 12 evaluations a step: at most 0.1 ms steps over 5 ms need ≥ 50
    steps); the settings are the values used."""
    mech = td.load_model("fourbar-toggle")
    free = td.simulate(mech, t_out="0:1ms:5ms", rtol=1e-10)
    capped = td.simulate(mech, t_out="0:1ms:5ms", rtol=1e-10, max_step=1e-4)
    np.testing.assert_allclose(capped.t, np.arange(6) * 1e-3, rtol=0, atol=1e-18)
    s = capped.settings
    assert (s["rtol"], s["atol"], s["max_step"]) == (1e-10, 1e-13, 1e-4)
    assert s["t_out"] == pytest.approx([k * 1e-3 for k in range(6)])
    assert s["n_out"] is None
    assert s["rhs_evaluations"] >= 12 * 50 > free.settings["rhs_evaluations"]
    # the same motion at the same times, however the steps were taken
    np.testing.assert_allclose(capped.theta, free.theta, rtol=0, atol=1e-8)


def test_rtol_scipy_would_change_is_refused() -> None:
    mech = td.load_model("fourbar-toggle")
    with pytest.raises(ModelError, match=r"rtol = 1e-15 is below 2\.22e-14"):
        td.simulate(mech, rtol=1e-15)
    with pytest.raises(ModelError, match="rtol"):
        td.Adaptive(rtol=1e-16)
    with pytest.raises(ModelError, match="max_step"):
        td.Adaptive(max_step=0.0)
    with pytest.raises(ModelError, match="RK4 integrator takes dt"):
        td.simulate(mech, integrator=td.RK4(dt=1e-5), atol=1e-9)
    # the smallest accepted rtol is the one used (no silent clamp)
    r = td.simulate(mech, rtol=RTOL_MIN, t_end=2e-4)
    assert r.settings["rtol"] == RTOL_MIN


def _with_table(d: dict[str, Any], **table: Any) -> Any:
    if "t_out" in table:
        d["operations"][0].pop("t_end", None)  # the run then ends at the last output
    d["operations"][0].update(table)
    return model_from_dict(d)


def test_operation_table_settings(fourbar_dict: dict[str, Any]) -> None:
    """The table's settings are used; keywords override them; bad values name the key."""
    mech = _with_table(fourbar_dict, rtol=1e-8, atol=1e-10, max_step="0.2 ms",
                       t_out="0:0.5ms:2ms")
    op = mech.operations[0]
    assert op.t_end == pytest.approx(2e-3)
    assert op.max_step == pytest.approx(2e-4)
    r = td.simulate(mech)
    assert (r.settings["rtol"], r.settings["atol"]) == (1e-8, 1e-10)
    assert r.settings["max_step"] == pytest.approx(2e-4)
    np.testing.assert_allclose(r.t, np.arange(5) * 5e-4, rtol=0, atol=1e-18)
    r2 = td.simulate(mech, rtol=1e-11, t_out=(0.0, 1e-3))
    assert r2.settings["rtol"] == 1e-11
    assert r2.settings["atol"] == 1e-10
    assert list(r2.t) == [0.0, 1e-3]
    for key, val, why in (("rtol", 1e-20, "rtol"), ("t_out", "3ms,1ms", "t_out"),
                          ("max_step", "-1 ms", "max_step")):
        d = json.loads(json.dumps(fourbar_dict))
        d["operations"][0].pop("t_out", None)
        with pytest.raises(ModelError, match=why):
            _with_table(d, **{key: val})


def test_cli_options(capsys: pytest.CaptureFixture[str], tmp_path: Any) -> None:
    """--t-out / --max-step / --atol on ``run`` reach the integrator (the CSV holds the
    asked times; the summary's settings the values); the breaker commands refuse
    --max-step on an engine that would not use it, before any work."""
    csv = tmp_path / "r.csv"
    assert main(["run", "fourbar-toggle", "--t-out", "0:1ms:4ms", "--max-step", "0.5 ms",
                 "--atol", "1e-12", "--json", "--csv", str(csv)]) == 0
    out = json.loads(capsys.readouterr().out)
    s = out["settings"]
    assert (s["atol"], s["max_step"], s["rtol"]) == (1e-12, 5e-4, td.Adaptive.rtol)
    t = np.loadtxt(csv, delimiter=",", skiprows=1, usecols=0)
    np.testing.assert_allclose(t, np.arange(5) * 1e-3, rtol=0, atol=1e-15)
    for argv, why in ((["run", "fourbar-toggle", "--t-out", "3ms,1ms"], "increase"),
                      (["close", "vacuum-breaker", "--max-step", "1ms"], "--engine coupled"),
                      (["sequence", "vacuum-breaker", "O-C", "--engine", "coupled",
                        "--t-out", "0:1ms:2ms"], "a sequence runs several")):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert why in err
        assert "Traceback" not in err
        assert len(err.splitlines()) == 1


def test_coupled_settings_refuse_and_record() -> None:
    from toggledyn.dynamics.coupled import CoupledSettings

    with pytest.raises(ModelError, match="rtol"):
        CoupledSettings(rtol=1e-15)
    cs = CoupledSettings(t_out="0:1ms:3ms")  # type: ignore[arg-type]
    assert cs.t_out == pytest.approx((0.0, 1e-3, 2e-3, 3e-3))
    assert math.isinf(cs.max_step)
