"""The HTML report's content: escaping, self-containment, one copy of each number.

(The reports are loaded in a real browser in ``tests/browser``.)
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pytest

import toggledyn as td
from toggledyn.breaker.analyser import AnalyserReport, Check, Window
from toggledyn.design.study import run_study, study_from_dict
from toggledyn.energy import ledger
from toggledyn.report.html import (
    _analyser_section,
    _Page,
    model_report_html,
    operation_report,
    study_report_html,
)

EVIL = "<script>alert('x')</script> & \"co\""

_DATA = re.compile(r'<script type="application/json" id="([^"]+)">(.*?)</script>', re.S)


@pytest.fixture(scope="module")
def fourbar_report() -> tuple[str, Any, Any]:
    import tomllib

    d = tomllib.loads(td.example_path("fourbar-toggle").read_text(encoding="utf-8"))
    d["name"] = EVIL
    d["description"] = "<i>described</i> & tested"
    mech = td.model_from_dict(d)
    r = td.simulate(mech, mech.operations[0])
    text = model_report_html(mech, [operation_report(mech, r)], source="a<b>.toml",
                             n_frames=12)
    return text, mech, r


def test_user_strings_are_escaped_and_nothing_is_fetched(
        fourbar_report: tuple[str, Any, Any]) -> None:
    text, _, _ = fourbar_report
    assert "<script>alert" not in text
    assert "<i>described</i>" not in text
    assert "&lt;script&gt;alert(&#x27;x&#x27;)&lt;/script&gt; &amp; &quot;co&quot;" in text
    assert "a&lt;b&gt;.toml" in text
    # two inline scripts (plotly, the report's own) and JSON data blocks, nothing else
    tags = re.findall(r"<script[^>]*>", text)
    assert tags.count("<script>") == 2
    assert all(t == "<script>" or t.startswith('<script type="application/json"') for t in tags)
    assert not re.search(r"<(?:script|link|img|iframe)\b[^>]*\b(?:src|href)\s*=", text)
    blocks = dict(_DATA.findall(text))
    assert "\\u003cscript\\u003e" in "".join(blocks.values())
    for ident, body in blocks.items():
        json.loads(body)  # strict JSON (no NaN), one block per plot and animation
        assert f'id="{ident[:-len("-data")]}"' in text


def test_report_numbers_are_the_ledgers_and_the_results(
        fourbar_report: tuple[str, Any, Any]) -> None:
    text, mech, r = fourbar_report
    L = ledger(r, mech)
    for k, v in L.released.items():
        assert f"<td>{k}</td><td></td><td>{v:.6g}</td>" in text
    assert f"<td>{L.residual:.6g}</td>" in text
    events = re.search(r'<table class="td-events">.*?</table>', text, re.S)
    assert events is not None
    assert events.group(0).count("<tr>") == len(r.events) + 1  # and the header
    blocks = dict(_DATA.findall(text))
    anim = next(json.loads(b) for i, b in blocks.items() if i.startswith("td-anim-"))
    assert len(anim["frames"]) == 12
    assert anim["frames"][-1]["t"] == pytest.approx(r.t[-1])
    assert "Validation against Exudyn: not run" in text
    assert text.count('class="td-plot"') == 4  # travel, speed, energy, Sankey
    assert text.count('<figure class="td-drawing"><svg') == 2


def _check(q: str, window: Window, poles: dict[str, float], overall: float) -> Check:
    pp = {k: window.contains(v) for k, v in poles.items()}
    return Check(q, q.replace("_", " "), "ms", 1e3, window, overall, poles, pp,
                 window.contains(overall) and all(pp.values()))


def test_analyser_section_marks_each_failure() -> None:
    checks = (_check("closing_time", Window(None, 0.0105), {"p1": 0.010, "p2": 0.011}, 0.011),
              _check("pole_spread", Window(None, 0.002), {}, 0.001))
    rep = AnalyserReport("close", "closing", "spec <x>", checks, ("p1", "p2"))
    page = _Page("t")
    _analyser_section(page, rep)
    out = "".join(page.parts)
    assert 'data-verdict="FAIL"' in out
    assert "spec &lt;x&gt;" in out
    assert '<td class="td-pass">10.000</td><td class="td-fail">11.000</td>' in out
    assert '<td class="td-pass">PASS</td>' in out  # the pole spread
    assert "p1 PASS, p2 FAIL" in out


REG = {"f": ("J", "objective"), "g": ("", "constraint"), "ok": ("", "flag")}


def analytic(d: Mapping[str, float]) -> dict[str, float]:
    k = d.get("springs.drive.stiffness", 500.0) / 1000
    mu = d.get("joints.A.mu", 0.15)
    f = (k - 0.8) ** 2 + (mu - 0.1) ** 2 * 10 + 0.01 * d.get("@closing_energy", 1.0)
    return {"f": f, "g": k + mu, "ok": float(d.get("@closing_energy", 1.0) > 0.42)}


VARS = [{"path": "springs.drive.stiffness", "lower": 100, "upper": 1500},
        {"path": "joints.A.mu", "lower": 0.0, "upper": 0.4}]


@pytest.mark.parametrize(("data", "plots", "heading", "best"), [
    ({"kind": "sensitivity", "responses": ["f", "g"],
      "variables": [{"path": v["path"]} for v in VARS]}, 2, "Tornado", None),
    ({"kind": "optimize", "variables": VARS,
      "optimize": {"objective": "f", "constraints": [{"response": "g", "max": 0.8}]}},
     1, "Convergence", "the optimum: springs.drive.stiffness = "),
    ({"kind": "montecarlo", "responses": ["f", "g"],
      "variables": [{"path": "joints.A.mu", "distribution": "normal", "sd": 0.02}],
      "montecarlo": {"n": 30, "success": {"response": "g", "max": 0.65}}},
     2, "Distributions", None),
])
def test_study_report_of_each_kind(data: dict[str, Any], plots: int, heading: str,
                                   best: str | None) -> None:
    study = study_from_dict({"model": "fourbar-toggle", "name": "t<&>", **data}, registry=REG)
    res = run_study(study, evaluator=analytic, workers=1)
    text = study_report_html(res)
    assert text.count('class="td-plot"') == plots
    assert f">{heading}</h2>" in text
    assert "t&lt;&amp;&gt;" in text
    assert "<td>t<&></td>" not in text
    assert text.count('<table class="td-designs">') == 1
    rows = re.search(r'<table class="td-designs">.*?</table>', text, re.S)
    assert rows is not None
    assert rows.group(0).count("<tr>") == len(res.records) + 1  # and the header
    if best is not None:
        opt = res.summary["optimum"]["inputs"]["springs.drive.stiffness"]
        assert best + f"{opt:.6g}" in text
    assert '<figure class="td-drawing"><svg' in text


def test_report_command_errors_before_simulating(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    from toggledyn.cli import main

    assert main(["report", "fourbar-toggle", "-o", str(tmp_path / "r.png")]) == 2
    assert "give -o NAME.html" in capsys.readouterr().err
    assert main(["report", "fourbar-toggle", "--operation", "nope", "-o",
                 str(tmp_path / "r.html")]) == 2
    assert "no operation named 'nope'" in capsys.readouterr().err
    spec = tmp_path / "s.toml"
    spec.write_text('[closing]\nwipe = ["3 mm", "2 mm"]\n', encoding="utf-8")
    assert main(["report", "vacuum-breaker", "--spec", str(spec), "-o",
                 str(tmp_path / "r.html")]) == 2
    assert "closing.wipe: min '3 mm' is above max '2 mm'" in capsys.readouterr().err
    assert not (tmp_path / "r.html").exists()


def test_command_line_imports_no_plotting() -> None:
    code = ("import sys, toggledyn, toggledyn.cli; "
            "bad = [m for m in ('matplotlib', 'plotly', 'pandas') if m in sys.modules]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_study_report_of_a_minimum_energy_search(tmp_path: Path) -> None:
    text = td.example_path("fourbar-toggle").read_text(encoding="utf-8")
    text = text.replace('mode = "tension"', 'mode = "tension"\nrole = "closing"', 1)
    (tmp_path / "m.toml").write_text(text, encoding="utf-8")
    study = study_from_dict({"kind": "minimum-energy", "model": "m.toml", "name": "t",
                             "minimum_energy": {"mode": "stiffness", "success": "ok",
                                                "tol": 0.01}},
                            base_dir=tmp_path, registry=REG)
    res = run_study(study, evaluator=analytic, workers=1)
    html = study_report_html(res)
    assert ">Bracket</h2>" in html
    assert html.count('class="td-plot"') == 1
    hi = res.summary["factor_bracket"][1]
    assert f"the least closing-energy factor that succeeds: @closing_energy = {hi:.6g}" in html
    data = dict(_DATA.findall(html))
    fig = json.loads(next(b for i, b in data.items() if i.startswith("td-bracket")))
    n_ok = sum(e["success"] for e in res.summary["evaluations"])
    assert len(fig["data"][0]["x"]) == n_ok  # the designs that succeed
    assert len(fig["data"][1]["x"]) == len(res.summary["evaluations"]) - n_ok


def test_report_with_the_dynamic_margin(tmp_path: Path) -> None:
    """``report --margin`` brackets the closing-spring preload and writes the margin: the
    bracket the coupled engine also finds on the reference breaker (×0.9563 fails,
    ×0.9617 latches; tests/validation/test_tabulated.py checks both ends there)."""
    from toggledyn.cli import main

    out = tmp_path / "margin.html"
    assert main(["report", "vacuum-breaker", "--operation", "close", "--margin",
                 "-o", str(out)]) == 0
    text = out.read_text(encoding="utf-8")
    m = re.search(r"dynamic margin\s+([0-9.]+) % of the closing spring.*?preload "
                  r"×([0-9.]+), fails at ×([0-9.]+)", text)
    assert m is not None
    pct, ok, fails = (float(g) for g in m.groups())
    assert 0.9563 <= fails < ok <= 0.9617 + 1e-4
    assert 0.0 < pct < 10.0
