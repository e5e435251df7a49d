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
