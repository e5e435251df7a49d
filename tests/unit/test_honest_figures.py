"""Outputs that used to mislead, checked by content:

* the energy stack of ``close --plot`` sums to the books (it left out the energy held in
  the compliant contacts: a 1.08 J gap while the books closed to 1e-8);
* event labels do not pile up; a yes/no response's histogram is visible (counts);
* the optimizer's iteration count is its history's, and a constraint whose boundary the
  optimum sits on is active;
* ``torque`` stays between the hard stops;
* units in the CSV/DataFrame; the clamp force at lock in a clamp's summary;
* plotting never switches the user's matplotlib backend.
"""

from __future__ import annotations

import itertools
import json
import math
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import toggledyn as td
from toggledyn.cli import main

matplotlib = pytest.importorskip("matplotlib")

from matplotlib.patches import Rectangle  # noqa: E402

from toggledyn.report import breaker_plots as bp  # noqa: E402


@pytest.fixture(scope="module")
def clamp() -> tuple[td.Mechanism, td.SimulationResult]:
    mech = td.load_model("toggle-clamp")
    return mech, td.simulate(mech)


# ------------------------------------------------------------------------- energy stack
def test_close_plot_energy_stack_sums_to_the_books(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    seen: dict[str, Any] = {}
    real = bp.plot_energy_stack

    def spy(t_s: np.ndarray, terms: Mapping[str, np.ndarray], released: np.ndarray | None = None,
            title: str = "", **kw: Any) -> Any:
        seen.update(t=t_s, terms=dict(terms), released=released)
        fig = real(t_s, terms, released, title, **kw)
        seen["fig"] = fig
        return fig
    monkeypatch.setattr(bp, "plot_energy_stack", spy)
    # 18 ms: the poles touch their fixed contacts (17.1 ms) and lift off their cages
    assert main(["close", "vacuum-breaker", "--no-margin", "--t-end", "0.018", "--json",
                 "--plot", str(tmp_path)]) == 0
    books = json.loads(capsys.readouterr().out)["ledger"]
    terms, released = seen["terms"], seen["released"]
    total = np.sum(list(terms.values()), axis=0)
    # at every instant, to the books' own residual
    assert np.max(np.abs(total - released)) < 1e-6
    # at the end, to the ledger the command prints
    assert released[-1] == pytest.approx(books["released_J"]["closing"], abs=1e-6)
    held = terms["held in compliant contacts"]
    assert np.max(held) > 0.3  # the energy the stack used to leave out (J)
    assert np.min(held) < 0.0  # the spring cages give theirs back as the poles lift
    # the figure prints the gap it draws
    gap_text = next(t.get_text() for t in seen["fig"].axes[0].texts
                    if t.get_text().startswith("released − Σ terms"))
    gap = float(gap_text.split("largest ")[1].split(" J")[0])
    assert abs(gap) < 1e-6
    assert (tmp_path / "close-energy.png").is_file()


# ------------------------------------------------------------------------- event labels
def test_event_labels_do_not_overlap(clamp: tuple[td.Mechanism, td.SimulationResult]) -> None:
    from toggledyn.report.plots import plot_motion

    _, res = clamp
    assert len(res.events) >= 12  # impacts and reversals in the last 10 ms
    fig = plot_motion(res)
    ax = fig.axes[0]
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    labels = [t for t in ax.texts if t.get_text()]
    assert 0 < len(labels) < len(res.events)  # merged
    text = " ".join(t.get_text() for t in labels)
    assert "impact handle_stop" in text
    assert "×" in text
    boxes = [t.get_window_extent(r) for t in labels]
    for a, b in itertools.combinations(boxes, 2):
        assert not a.overlaps(b)


# ------------------------------------------------------------------------- histograms
def test_yes_no_histogram_shows_the_counts() -> None:
    from toggledyn.design.study import run_study, study_from_dict
    from toggledyn.report.study_plots import plot_histograms

    def evaluate(design: Mapping[str, float]) -> dict[str, float]:
        y = design["joints.A.mu"]
        return {"y": y, "ok": float(y < 0.16)}
    study = study_from_dict({
        "kind": "montecarlo", "model": "fourbar-toggle", "responses": ["y", "ok"],
        "variables": [{"path": "joints.A.mu", "distribution": "normal", "sd": "10%"}],
        "montecarlo": {"n": 200, "seed": 3, "success": "ok"}},
        registry={"y": ("", "mu"), "ok": ("", "y below 0.16")})
    res = run_study(study, evaluator=evaluate, workers=1)
    ok = np.array([r.get("ok") for r in res.records])
    fig = plot_histograms(res, ["ok"])
    ax = fig.axes[0]
    bars = [p for p in ax.patches if isinstance(p, Rectangle)]
    assert [round(b.get_height()) for b in bars] == [int(np.sum(ok == 0)), int(np.sum(ok == 1))]
    assert min(b.get_width() for b in bars) > 0.3  # visible, not a sliver
    assert [t.get_text() for t in ax.get_xticklabels()] == ["no (0)", "yes (1)"]


# ------------------------------------------------------------------------- optimizer
def test_optimizer_iterations_and_a_boundary_constraint_is_active() -> None:
    from toggledyn.design.study import run_study, study_from_dict
    from toggledyn.study_cli import format_result

    def evaluate(design: Mapping[str, float]) -> dict[str, float]:
        k = design["springs.drive.stiffness"]
        return {"f": k / 1000.0, "latched": float(k >= 850.0)}  # a yes/no response
    study = study_from_dict({
        "kind": "optimize", "model": "fourbar-toggle",
        "variables": [{"path": "springs.drive.stiffness", "lower": "0.1 kN/m",
                       "upper": "2 kN/m", "start": "1500 N/m"}],
        "optimize": {"objective": "f", "method": "COBYLA", "tol": 1e-8, "maxiter": 200,
                     "constraints": ["latched"]}},
        registry={"f": ("", "k / 1 kN/m"), "latched": ("", "latches")})
    res = run_study(study, evaluator=evaluate, workers=1)
    s = res.summary
    k = s["optimum"]["inputs"]["springs.drive.stiffness"]
    assert k == pytest.approx(850.0, rel=1e-2)
    assert s["optimum"]["responses"]["latched"] == 1.0
    # the margin of a yes/no constraint is 1 at the optimum: active by its boundary
    assert s["active_constraints"] == ["latched"]
    assert s["iterations"] == len(s["history"]) - 1 > 0
    text = "\n".join(format_result(res))
    assert f"({s['iterations']} iterations" in text
    assert "active     latched" in text


# ------------------------------------------------------------------------- torque
def test_torque_stops_at_the_hard_stop(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["torque", "toggle-clamp", "--json", "--n", "41"]) == 0
    s = json.loads(capsys.readouterr().out)
    stop = math.radians(-8.0)  # handle_stop: joint O (the coordinate) >= -8 deg
    assert s["range_limited_by_stop"] == "handle_stop"
    assert s["theta_to"] == pytest.approx(stop, abs=1e-9)
    assert min(s["theta"]) >= stop - 1e-9
    assert s["theta_at_max_required"] >= stop - 1e-9


# ------------------------------------------------------------------------- units, clamp
def test_units_of_the_series(clamp: tuple[td.Mechanism, td.SimulationResult],
                             tmp_path: Path) -> None:
    mech, res = clamp
    u = res.units(mech)
    assert u["t"] == "s"
    assert u["theta"] == "rad"
    assert u["omega"] == "rad/s"
    assert u["spring.handle_spring.length"] == "rad"  # a torsion spring
    assert u["spring.handle_spring.force"] == "N·m"
    assert u["spring.workpiece.force"] == "N"
    assert u["friction.guide.load"] == "N"
    assert u["friction.O.load"] == "N·m"
    assert u["point.plunger.C.x"] == "m"
    assert u["energy.total"] == "J"
    assert res.units()["spring.workpiece.force"] == "?"  # without the mechanism: unknown
    pytest.importorskip("pandas")
    assert res.to_dataframe(mech).attrs["units"]["body.rod.angle"] == "rad"
    out = tmp_path / "c.csv"
    res.to_csv(str(out), mech)
    header = out.read_text(encoding="utf-8").splitlines()[0].split(",")
    assert "spring.workpiece.force [N]" in header
    assert header[0] == "t [s]"


def test_clamp_force_at_lock(clamp: tuple[td.Mechanism, td.SimulationResult]) -> None:
    from toggledyn.cli import _clamp_forces

    mech, res = clamp
    assert res.status == "rest"
    forces = _clamp_forces(mech, res)
    # the workpiece spring (20 kN/m, free length 62 mm from W at x = 200 mm) pressed by
    # the plunger's point C at its final position
    x = float(res["point.plunger.C.x"][-1])
    expected = 20e3 * max(0.062 - (0.200 - x), 0.0)
    assert forces["workpiece"] == pytest.approx(expected, rel=1e-9)
    assert forces["workpiece"] > 0


# ------------------------------------------------------------------------- backend
def test_plotting_leaves_the_users_backend_alone(tmp_path: Path) -> None:
    code = (
        "import sys, matplotlib\n"
        "matplotlib.use('svg')\n"
        "import numpy as np, toggledyn as td\n"
        "from toggledyn.report.draw import draw_figure\n"
        "from toggledyn.report import breaker_plots as bp, plots\n"
        "m = td.load_model('toggle-clamp')\n"
        "plots.save(draw_figure(m), sys.argv[1])\n"
        "t = np.linspace(0, 1, 5)\n"
        "bp.plot_travel(t, {'a': t}, [(0.5, 'touch')])\n"
        "bp.plot_sankey('E1', 1.0, {'E2': 0.5, 'E3': 0.5})\n"
        "assert matplotlib.get_backend() == 'svg', matplotlib.get_backend()\n"
        "assert 'matplotlib.pyplot' not in sys.modules\n"
        "print('ok')\n")
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path / "d.png")],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"
    assert (tmp_path / "d.png").read_bytes()[:4] == b"\x89PNG"
