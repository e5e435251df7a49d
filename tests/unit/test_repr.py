"""Jupyter displays: a short ``repr`` (not the arrays), and an HTML summary with an
inline figure; user strings escaped; without matplotlib the table alone."""

from __future__ import annotations

import base64
import re
import sys

import pytest
from tests.conftest import example_dict

import toggledyn as td

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def res() -> td.SimulationResult:
    return td.simulate(td.load_model("fourbar-toggle"), t_end=0.01,
                       integrator=td.Adaptive(n_out=101))


def _png(html: str) -> bytes:
    m = re.search(r"data:image/png;base64,([A-Za-z0-9+/=]+)", html)
    assert m, "an inline PNG"
    return base64.b64decode(m.group(1))


def test_result_repr_is_one_short_line(res: td.SimulationResult) -> None:
    text = repr(res)
    assert "\n" not in text
    assert len(text) < 200
    assert text.startswith(f"<SimulationResult {res.model}/{res.operation}: status {res.status}")
    assert f"t_end {res.t_end * 1e3:.4g} ms" in text
    assert f"{len(res.t)} samples" in text


def test_result_html_has_the_summary_and_a_figure(res: td.SimulationResult) -> None:
    pytest.importorskip("matplotlib")
    html = res._repr_html_()
    assert "<table" in html
    assert res.status in html
    assert f"{res.t_end * 1e3:.4f} ms" in html
    assert _png(html)[:8] == PNG
    assert len(html) < 200_000  # a figure, not the arrays


def test_mechanism_repr_and_html_escape_user_strings() -> None:
    pytest.importorskip("matplotlib")
    d = example_dict("fourbar-toggle")
    d["name"] = "<b>bold</b> & co"
    mech = td.model_from_dict(d)
    text = repr(mech)
    assert "\n" not in text
    assert len(text) < 300
    assert f"{len(mech.bodies)} bodies" in text
    assert "operations: snap" in text
    html = mech._repr_html_()
    assert "&lt;b&gt;bold&lt;/b&gt; &amp; co" in html
    assert "<b>bold</b>" not in html
    assert _png(html)[:8] == PNG


def test_html_without_matplotlib_is_the_table_alone(res: td.SimulationResult,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    html = res._repr_html_()
    assert "<table" in html
    assert "install matplotlib" in html
    assert "data:image/png" not in html
