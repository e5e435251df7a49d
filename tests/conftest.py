"""Shared fixtures: fresh copies of the bundled example files as parsed TOML dicts.

Tests that build a model variant load an example with :mod:`tomllib`, change the dict
and pass it to :func:`toggledyn.model_from_dict`; no temporary files are needed.
"""

from __future__ import annotations

import copy
import tomllib
from collections.abc import Callable
from functools import cache
from typing import Any

import pytest

import toggledyn as td

EXAMPLES: tuple[str, ...] = ("fourbar-toggle", "slider-crank-toggle")


@cache
def _parsed(name: str) -> dict[str, Any]:
    return tomllib.loads(td.example_path(name).read_text(encoding="utf-8"))


def example_dict(name: str) -> dict[str, Any]:
    """A fresh, independent copy of the bundled example ``name`` as a parsed TOML dict."""
    return copy.deepcopy(_parsed(name))


@pytest.fixture
def load_example_dict() -> Callable[[str], dict[str, Any]]:
    """Factory fixture: ``load_example_dict("fourbar-toggle")`` -> a mutable dict copy."""
    return example_dict


@pytest.fixture
def fourbar_dict() -> dict[str, Any]:
    """A mutable copy of the bundled ``fourbar-toggle`` model file."""
    return example_dict("fourbar-toggle")


@pytest.fixture(scope="session")
def _nominal_breaker_close() -> tuple[Any, Any]:
    """The reference breaker's nominal closing (coupled friction, default settings),
    simulated once per test session."""
    from toggledyn.dynamics.coupled import simulate_coupled

    mech = td.load_model("vacuum-breaker")
    return mech, simulate_coupled(mech, "close", friction="coupled")


@pytest.fixture
def reuse_nominal_breaker_close(_nominal_breaker_close: tuple[Any, Any],
                                monkeypatch: pytest.MonkeyPatch) -> None:
    """Commands that simulate the reference breaker's nominal closing (``close``,
    ``report``) get the session's one simulation of it (a copy) instead of running it
    again; every other simulation runs as usual.  For tests of the command plumbing."""
    import dataclasses

    import toggledyn.dynamics.coupled as coupled

    mech0, r0 = _nominal_breaker_close
    real = coupled.simulate_coupled

    def simulate(mech: Any, op: Any, settings: Any = None, friction: str = "coupled",
                 t_end: float | None = None, **kw: Any) -> Any:
        same = (op == "close" and friction == "coupled" and t_end is None and not kw
                and (settings is None or settings == coupled.CoupledSettings())
                and mech == mech0)
        if same:
            return dataclasses.replace(r0, channels=dict(r0.channels))
        return real(mech, op, settings=settings, friction=friction, t_end=t_end, **kw)

    monkeypatch.setattr(coupled, "simulate_coupled", simulate)
