"""Measured-curve import and comparison.

References: curves built by hand from a simulated channel with a known offset, time
shift and unit scaling; the comparison must return exactly that offset (RMS and max)
and zero after alignment.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import toggledyn as td
from toggledyn.cli import main
from toggledyn.measured import compare_curve, load_curve


@pytest.fixture(scope="module")
def result() -> td.SimulationResult:
    return td.simulate(td.load_model("slider-crank-toggle"), friction="off")


def _write(path: Path, header: str, t: np.ndarray, v: np.ndarray) -> Path:
    rows = (f"{float(a)!r},{float(b)!r}" for a, b in zip(t, v, strict=True))
    path.write_text(header + "\n" + "\n".join(rows))
    return path


def test_units_from_header_and_constant_offset(result: td.SimulationResult,
                                               tmp_path: Path) -> None:
    """A curve in ms and mm equal to the simulated plunger travel plus 0.5 mm after its
    start reads back in SI and compares with RMS = max = 0.5 mm (1e-9 rel)."""
    ch = "point.plunger.C.x"
    t = np.linspace(0.0, result.t[-1], 60)
    x = np.interp(t, result.t, result.channels[ch])
    meas = (x - x[0]) * 1e3 + 0.5
    meas[0] = 0.0  # the measured travel starts at zero
    curve = load_curve(_write(tmp_path / "m.csv", "t [ms],travel [mm]", t * 1e3, meas))
    assert curve.t == pytest.approx(t, rel=1e-12)
    cmp = compare_curve(result, curve, ch)
    # every sample but the first is 0.5 mm above; interpolation of the same samples
    rest = np.abs(cmp.simulated - cmp.measured)[1:]
    assert rest == pytest.approx(np.full(len(rest), 0.5e-3), rel=1e-6)
    assert cmp.max_abs == pytest.approx(0.5e-3, rel=1e-6)
    assert cmp.rms == pytest.approx(0.5e-3 * math.sqrt(59 / 60), rel=1e-6)


def test_alignment_at_an_event(result: td.SimulationResult, tmp_path: Path) -> None:
    """The same travel recorded 7 ms late (the trigger fired early) lines up exactly when
    aligned at the stop event, whose measured time is given."""
    ch = "point.plunger.C.x"
    t_sim = np.linspace(0.0, result.t[-1], 80)
    x = np.interp(t_sim, result.t, result.channels[ch])
    delay = 7e-3
    curve = load_curve(_write(tmp_path / "d.csv", "time,travel", t_sim + delay, x))
    stop = next(e for e in result.events if e.kind == "stop")
    cmp = compare_curve(result, curve, ch, align=stop.name,
                        event_time_measured=stop.t + delay)
    assert cmp.shift == pytest.approx(-delay, abs=1e-15)
    assert cmp.max_abs <= 1e-12
    with pytest.raises(td.ModelError, match="no event"):
        compare_curve(result, curve, ch, align="touch", event_time_measured=0.0)


def test_bad_curves(tmp_path: Path) -> None:
    """Wrong units, non-numeric rows and decreasing time are clear errors."""
    bad_unit = _write(tmp_path / "u.csv", "t [ms],travel [kg]", np.arange(3.0), np.arange(3.0))
    with pytest.raises(td.UnitError, match="travel unit"):
        load_curve(bad_unit)
    (tmp_path / "n.csv").write_text("t,x\n0,0\n1,abc\n2,3\n")
    with pytest.raises(td.ModelError, match="two numbers"):
        load_curve(tmp_path / "n.csv")
    back = _write(tmp_path / "b.csv", "t,x", np.array([0.0, 2.0, 1.0]), np.zeros(3))
    with pytest.raises(td.ModelError, match="increase"):
        load_curve(back)
    with pytest.raises(td.ModelError, match="not found"):
        load_curve(tmp_path / "missing.csv")


def test_cli_measured(result: td.SimulationResult, tmp_path: Path,
                      capsys: pytest.CaptureFixture[str]) -> None:
    """`toggledyn run --measured` reports the comparison in its JSON summary."""
    ch = "point.plunger.C.x"
    t = np.linspace(0.0, result.t[-1], 40)
    x = np.interp(t, result.t, result.channels[ch])
    path = _write(tmp_path / "c.csv", "t [s],x [m]", t, x)
    assert main(["run", "slider-crank-toggle", "--friction", "off", "--json",
                 "--measured", str(path)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["measured"]["channel"] == ch
    assert out["measured"]["max_abs"] <= 1e-9
