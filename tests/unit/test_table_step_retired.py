"""The Python tabulated equation of motion (``Adaptive(table_step=...)``) is retired in
favour of the compiled engine: asking for it is an error that names the replacement,
not a silently different run."""

from __future__ import annotations

import math

import pytest

import toggledyn as td
from toggledyn.errors import ModelError


def test_table_step_is_refused_with_the_replacement() -> None:
    with pytest.raises(ModelError, match="engine='tabulated'"):
        td.Adaptive(table_step=math.radians(0.5))


def test_the_exact_run_no_longer_reports_a_table_step() -> None:
    r = td.simulate(td.load_model("fourbar-toggle"), friction="off", rtol=1e-6, atol=1e-9)
    assert r.settings["provider"] == "exact"
    assert "table_step" not in r.settings
