"""SimulationResult export: DataFrame, CSV, JSON summary; lazy heavy imports."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import toggledyn as td


@pytest.fixture(scope="module")
def result() -> td.SimulationResult:
    return td.simulate(td.load_model("fourbar-toggle"), integrator=td.Adaptive(n_out=51))


def test_dataframe_has_time_index_and_all_channels(result: td.SimulationResult) -> None:
    pd = pytest.importorskip("pandas")
    df = result.to_dataframe()
    assert isinstance(df, pd.DataFrame)
    assert df.index.name == "t"
    np.testing.assert_array_equal(df.index.to_numpy(), result.t)
    assert len(df) == len(result.t)
    for col in ("theta", "omega", "alpha"):
        np.testing.assert_array_equal(df[col].to_numpy(), result[col])
    assert set(result.channels) <= set(df.columns)
    for name in ("body.rocker.angle", "spring.drive.force", "energy.kinetic", "I", "M"):
        assert name in df.columns
        np.testing.assert_array_equal(df[name].to_numpy(), result.channels[name])
    assert "t" not in df.columns


def test_csv_roundtrip(result: td.SimulationResult, tmp_path: Path) -> None:
    out = tmp_path / "run.csv"
    result.to_csv(str(out))
    assert out.is_file()
    with out.open(newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    # each header names its SI unit, as a measured curve's header does
    assert header[0] == "t [s]"
    assert header[1:4] == ["theta [rad]", "omega [rad/s]", "alpha [rad/s²]"]
    assert "body.crank.angle [rad]" in header
    assert "energy.total [J]" in header
    header = [h.split(" [")[0] for h in header]
    assert len(body) == len(result.t)
    data = np.array(body, dtype=float)
    np.testing.assert_allclose(data[:, 0], result.t, rtol=1e-15, atol=0)
    k = header.index("theta")
    np.testing.assert_allclose(data[:, k], result.theta, rtol=1e-15, atol=1e-300)
    k = header.index("spring.drive.length")
    np.testing.assert_allclose(data[:, k], result["spring.drive.length"], rtol=1e-15)


def test_summary_keys_and_values(result: td.SimulationResult) -> None:
    s = result.summary()
    for key in ("t_end_s", "theta_end_rad", "energy_drift_rel", "events", "status", "model",
                "operation"):
        assert key in s
    assert s["model"] == "fourbar-toggle"
    assert s["operation"] == "snap"
    assert s["t_end_s"] == result.t_end == result.t[-1]
    assert s["theta_end_rad"] == float(result.theta[-1])
    # the stop condition "crank at 0 deg" ended the run at θ = 0
    assert s["status"] == "stop"
    assert s["theta_end_rad"] == pytest.approx(0.0, abs=1e-9)
    assert s["energy_drift_rel"] == result.energy_drift_rel
    assert isinstance(s["events"], list)
    assert s["events"]
    ev = s["events"][-1]
    assert ev["kind"] == "stop"
    assert ev["name"] == "crank at 0 deg"
    assert ev["t_s"] == pytest.approx(result.t_end, abs=1e-12)
    json.loads(result.to_json())  # serializable


def test_summary_prismatic_coordinate_unit() -> None:
    """A prismatic coordinate reports theta_end_m (metres), not theta_end_rad."""
    import tomllib

    d = tomllib.loads(td.example_path("slider-crank-toggle").read_text(encoding="utf-8"))
    d["operations"] = [{"name": "push", "coordinate": "guide", "theta0": "120 mm",
                        "t_end": "5 ms"}]
    res = td.simulate(td.model_from_dict(d), integrator=td.RK4(dt=1e-4))
    s = res.summary()
    assert "theta_end_m" in s
    assert "theta_end_rad" not in s
    assert s["coordinate_unit"] == "m"
    assert s["theta_end_m"] == float(res.theta[-1])


def test_getitem_unknown_channel_lists_channels(result: td.SimulationResult) -> None:
    with pytest.raises(KeyError, match=r"no channel 'body\.nope\.x'; channels: "):
        result["body.nope.x"]


def test_events_are_time_ordered(result: td.SimulationResult) -> None:
    ts = [e.t for e in result.events]
    assert ts == sorted(ts)
    assert all(0.0 <= t <= result.t_end + 1e-15 for t in ts)
    assert all(math.isfinite(e.theta) and math.isfinite(e.omega) for e in result.events)


def _imported_after(code: str) -> dict[str, bool]:
    prog = ("import sys\n" + code + "\n"
            "print(','.join(str(m in sys.modules) for m in ('matplotlib', 'pandas')))")
    out = subprocess.run([sys.executable, "-c", prog], capture_output=True, text=True,
                         check=True, timeout=60)
    mpl, pd = out.stdout.strip().splitlines()[-1].split(",")
    return {"matplotlib": mpl == "True", "pandas": pd == "True"}


def test_import_does_not_load_matplotlib_or_pandas() -> None:
    """The package docstring: importing toggledyn loads neither matplotlib nor pandas."""
    assert _imported_after("import toggledyn") == {"matplotlib": False, "pandas": False}


def test_loading_and_simulating_do_not_load_matplotlib_or_pandas() -> None:
    """Both are optional extras ('plot', 'data'); core work must not need them."""
    code = ("import toggledyn as td\n"
            "r = td.simulate(td.load_model('fourbar-toggle'), integrator=td.RK4(dt=1e-3))\n"
            "r.summary()")
    assert _imported_after(code) == {"matplotlib": False, "pandas": False}


def test_sanity_of_subprocess_check() -> None:
    """The check above can fail: importing pandas is seen."""
    pytest.importorskip("pandas")
    assert _imported_after("import pandas")["pandas"] is True


def test_interrupted_write_keeps_the_previous_file(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """A write interrupted halfway leaves an existing file untouched and no temporary
    file behind; a completed write has the usual permissions."""
    import os

    import pytest

    from toggledyn.fileio import atomic_write

    target = tmp_path / "out.csv"
    target.write_text("previous\n")

    def broken(tmp: str) -> None:
        with open(tmp, "w") as fh:
            fh.write("half a fi")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(target, broken)
    assert target.read_text() == "previous\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]
    def complete(tmp: str) -> None:
        with open(tmp, "w") as fh:
            fh.write("new\n")

    atomic_write(target, complete)
    assert target.read_text() == "new\n"
    mask = os.umask(0)
    os.umask(mask)
    assert (target.stat().st_mode & 0o777) == (0o666 & ~mask)
