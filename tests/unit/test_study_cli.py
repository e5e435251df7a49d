"""``toggledyn study``: text and JSON output, plots, resume from the study file, and
clear errors; and every study plot renders to a file.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pytest

from toggledyn.design.study import StudyError, run_study, study_from_dict
from toggledyn.errors import ToggledynError
from toggledyn.report.study_plots import save_study_plots
from toggledyn.study_cli import add_study_parser, cmd_study, format_result

SWEEP = """\
kind = "sweep"
model = "fourbar-toggle"
responses = ["closed", "t_final_s", "energy_released_J"]
[simulation]
friction = "off"
[[variables]]
path = "springs.drive.stiffness"
lower = "0.4 kN/m"
upper = "0.6 kN/m"
n = 2
unit = "kN/m"
"""


def _run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="toggledyn")
    add_study_parser(parser.add_subparsers())
    args = parser.parse_args(argv)
    return int(args.func(args))


def test_cli_sweep_text_json_plot_and_resume(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    study = tmp_path / "stiff.toml"
    study.write_text(SWEEP, encoding="utf-8")
    assert _run(["study", str(study), "--workers", "1", "--quiet", "--plot",
                 str(tmp_path / "fig")]) == 0
    out = capsys.readouterr().out
    assert "study      stiff  (sweep)  model fourbar-toggle" in out
    assert "2 evaluated now, 0 from the study file, 0 failed" in out
    assert "springs.drive.stiffness [kN/m]" in out
    assert (tmp_path / "stiff.sqlite").is_file()
    png = tmp_path / "fig" / "stiff-sweep.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert _run(["study", str(study), "--json", "--workers", "1"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["kind"] == "sweep"
    assert data["complete"]
    assert (data["evaluated"], data["reused"]) == (0, 2)
    assert [d["inputs"]["springs.drive.stiffness"] for d in data["designs"]] == [400, 600]
    assert all(d["responses"]["closed"] == 1.0 for d in data["designs"])
    assert data["responses"]["t_final_s"]["unit"] == "s"


def test_cli_errors(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(SWEEP.replace('n = 2', 'n = 2\nsteps = 3'), encoding="utf-8")
    with pytest.raises(StudyError, match=r"unknown key\(s\) steps"):
        _run(["study", str(bad)])
    good = tmp_path / "good.toml"
    good.write_text(SWEEP, encoding="utf-8")
    _run(["study", str(good), "--workers", "1", "--quiet", "--limit", "1"])
    good.write_text(SWEEP.replace("0.6 kN/m", "0.7 kN/m"), encoding="utf-8")
    with pytest.raises(ToggledynError, match="different study definition"):
        _run(["study", str(good), "--workers", "1", "--quiet"])
    assert _run(["study", str(good), "--workers", "1", "--quiet", "--restart", "--store",
                 str(tmp_path / "other.sqlite")]) == 0
    ns = argparse.Namespace(study=str(good), workers=0, limit=None)
    with pytest.raises(ToggledynError, match="--workers must be >= 1"):
        cmd_study(ns)


REG = {"f": ("J", "objective"), "g": ("", "constraint"), "ok": ("", "flag")}


def analytic(d: Mapping[str, float]) -> dict[str, float]:
    k = d.get("springs.drive.stiffness", 500.0) / 1000
    mu = d.get("joints.A.mu", 0.15)
    f = (k - 0.8) ** 2 + (mu - 0.1) ** 2 * 10 + 0.01 * d.get("@closing_energy", 1.0)
    return {"f": f, "g": k + mu, "ok": float(d.get("@closing_energy", 1.0) > 0.42)}


VARS = [{"path": "springs.drive.stiffness", "lower": 100, "upper": 1500},
        {"path": "joints.A.mu", "lower": 0.0, "upper": 0.4}]


@pytest.mark.parametrize(("data", "tag", "text"), [
    ({"kind": "sweep", "responses": ["f", "g"], "variables": VARS[:1]}, "sweep", "#"),
    ({"kind": "sweep", "responses": ["f", "g"],
      "variables": [{**v, "n": 4} for v in VARS]}, "sweep", "#"),
    ({"kind": "sweep", "responses": ["f"], "sampling": {"method": "lhs", "n": 12},
      "variables": VARS}, "sweep", "#"),
    ({"kind": "sensitivity", "responses": ["f", "g"],
      "variables": [{"path": v["path"]} for v in VARS]}, "tornado", "normalized"),
    ({"kind": "optimize", "variables": VARS,
      "optimize": {"objective": "f", "constraints": [{"response": "g", "max": 0.8}]}},
     "convergence", "active     g"),
    ({"kind": "montecarlo", "responses": ["f", "g"],
      "variables": [{"path": "joints.A.mu", "distribution": "normal", "sd": 0.02}],
      "montecarlo": {"n": 50, "success": {"response": "g", "max": 0.65}}},
     "histograms", "P(fail)"),
])
def test_plots_and_text_of_every_kind(data: dict[str, Any], tag: str, text: str,
                                      tmp_path: Path) -> None:
    study = study_from_dict({"model": "fourbar-toggle", "name": "t", **data}, registry=REG)
    res = run_study(study, evaluator=analytic, workers=1)
    lines = format_result(res)
    assert any(text in line for line in lines), lines
    (path,) = save_study_plots(res, tmp_path)
    assert path.name == f"t-{tag}.png"
    assert path.stat().st_size > 1000
    json.dumps(res.as_dict())  # strict JSON-able (NaN as null)


def test_bracket_plot_and_text(tmp_path: Path) -> None:
    import toggledyn as td

    text = td.example_path("fourbar-toggle").read_text(encoding="utf-8")
    text = text.replace('mode = "tension"', 'mode = "tension"\nrole = "closing"', 1)
    (tmp_path / "m.toml").write_text(text, encoding="utf-8")
    study = study_from_dict({"kind": "minimum-energy", "model": "m.toml", "name": "t",
                             "minimum_energy": {"mode": "stiffness", "success": "ok",
                                                "tol": 0.01}},
                            base_dir=tmp_path, registry=REG)
    res = run_study(study, evaluator=analytic, workers=1)
    lo, hi = res.summary["factor_bracket"]
    assert lo < 0.42 <= hi
    assert hi - lo <= 0.01
    assert any("least factor that succeeds" in line for line in format_result(res))
    (path,) = save_study_plots(res, tmp_path)
    assert path.name == "t-bracket.png"
