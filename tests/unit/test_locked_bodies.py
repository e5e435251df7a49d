"""Operations that lock bodies: a locked body acts as ground ("a latch acting as ground").

Metamorphic reference: the bundled four-bar, whose ground pivot D and spring anchor S
are moved onto a separate *frame* body that is locked in the operation, must behave
exactly like the original (the frame is ground in a different costume).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

import toggledyn as td

THETAS = np.radians([0.0, 29.0, 60.0, 100.0, 125.0])


def _frame_fourbar(d: dict[str, Any]) -> dict[str, Any]:
    """D and S on a locked 'frame' body drawn at pose (40 mm, −30 mm, 25°)."""
    x0, y0, beta = 0.040, -0.030, math.radians(25)

    def local(p: tuple[float, float]) -> list[float]:
        dx, dy = p[0] - x0, p[1] - y0
        c, s = math.cos(beta), math.sin(beta)
        return [c * dx + s * dy, -s * dx + c * dy]

    d["bodies"]["frame"] = {"mass": "1 kg", "inertia": "1000 kg*mm^2",
                            "points": {"D": local((0.100, 0.0)), "S": local((0.060, -0.050))},
                            "pose": [x0, y0, beta]}
    del d["ground"]["D"], d["ground"]["S"]
    d["joints"]["D"]["a"] = "frame.D"
    d["springs"]["drive"]["a"] = "frame.S"
    d["operations"][0]["locked"] = ["frame"]
    return d


def test_locked_frame_body_acts_as_ground(
        load_example_dict: Callable[[str], dict[str, Any]]) -> None:
    """I, C, M of the frame variant equal those of the original four-bar (tolerance
    1e-10 relative); the frame has no coordinates."""
    plain = td.Dynamics(td.load_model("fourbar-toggle"))
    framed = td.Dynamics(td.model_from_dict(_frame_fourbar(load_example_dict("fourbar-toggle"))))
    assert framed.system.nq == plain.system.nq == 9
    for th in THETAS:
        a, b = plain.at(float(th)), framed.at(float(th))
        got = np.array([b.I, b.C, b.M])
        ref = np.array([a.I, a.C, a.M])
        np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-12)


def test_locked_body_name_must_exist(load_example_dict: Callable[[str], dict[str, Any]]
                                     ) -> None:
    d = load_example_dict("fourbar-toggle")
    d["operations"][0]["locked"] = ["latch"]
    with pytest.raises(td.ModelError, match=r"operation snap: locked body 'latch' is not a body"):
        td.model_from_dict(d)


def test_locked_latch_pinned_to_ground(load_example_dict: Callable[[str], dict[str, Any]]
                                       ) -> None:
    """Adding a latch pinned to ground at X and locking it must not change the four-bar
    (theory: a fixed body contributes no coordinates and its ground pin no constraint);
    reference: the original four-bar's I(θ), tolerance 1e-10 relative."""
    d = load_example_dict("fourbar-toggle")
    d["ground"]["X"] = ["0 mm", "80 mm"]
    d["bodies"]["latch"] = {"mass": "10 g", "inertia": "1 kg*mm^2",
                            "points": {"X": ["0 mm", "0 mm"]},
                            "pose": ["0 mm", "80 mm", "0 deg"]}
    d["joints"]["L"] = {"type": "revolute", "a": "ground.X", "b": "latch.X"}
    d["operations"][0]["locked"] = ["latch"]
    latched = td.Dynamics(td.model_from_dict(d))
    plain = td.Dynamics(td.load_model("fourbar-toggle"))
    for th in THETAS:
        assert latched.I(float(th)) == pytest.approx(plain.I(float(th)), rel=1e-10)
