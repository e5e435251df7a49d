"""Bad breaker, contact and assembly input gets errors that name the element."""

from __future__ import annotations

import tomllib

import pytest

import toggledyn as td
from toggledyn.dynamics.coupled import partition
from toggledyn.errors import ModelError
from toggledyn.examples import example_path
from toggledyn.model.loader import model_from_dict


def _data() -> dict:
    """The reference model as a flat dict: its [groups.pole] written out (every pole's
    element a table of its own, as in a file without groups)."""
    from toggledyn.model.groups import expand_groups

    return expand_groups(tomllib.loads(example_path("vacuum-breaker").read_text()))[0]


@pytest.mark.parametrize(("edit", "words"), [
    (lambda d: d["contacts"]["fixed1"].update(law="elastic"), ["contact fixed1", "law"]),
    (lambda d: d["contacts"]["fixed1"].update(restitution=1.5), ["contact fixed1",
                                                                 "restitution"]),
    (lambda d: d["contacts"]["fixed1"].update(stiffness=-1.0), ["contact fixed1", "stiffness"]),
    (lambda d: d["contacts"]["fixed1"].update(axis=[1.0, 1.0]), ["contact fixed1", "unit"]),
    (lambda d: d["contacts"]["fixed1"].update(b="ground.nowhere"), ["fixed1", "nowhere"]),
    (lambda d: d["contacts"]["fixed1"].update(colour="red"), ["contacts.fixed1", "colour"]),
    (lambda d: d["breaker"]["poles"]["pole1"].update(touch="fixed9"), ["pole1", "fixed9"]),
    (lambda d: d["breaker"].update(closing="shut"), ["breaker", "shut"]),
    (lambda d: d["breaker"].update(closing_window=["8 mm", "2 mm"]), ["closing_window"]),
    (lambda d: d["hard_stops"]["toggle_stop"].update(latch="yes"), ["latch", "true or false"]),
])
def test_bad_breaker_input(edit, words) -> None:  # type: ignore[no-untyped-def]
    d = _data()
    edit(d)
    with pytest.raises(ModelError) as exc:
        model_from_dict(d)
    for w in words:
        assert w in str(exc.value)


def test_an_assembly_without_a_coordinate_is_named() -> None:
    d = _data()
    # a second body on the pole guide makes a two-joint assembly that needs a coordinate
    d["bodies"]["rod1"] = {"mass": 0.1, "inertia": 1e-5, "cg": [0.16, 0.0],
                           "points": {"P": [0.16, 0.0]}}
    d["joints"]["rod_pin"] = {"type": "revolute", "a": "pole1.tip", "b": "rod1.P"}
    d["bodies"]["rod1"]["points"]["P"] = [0.16, 0.05]
    mech = model_from_dict(d)
    with pytest.raises(ModelError) as exc:
        partition(mech, mech.operation("close"))
    assert "pole1" in str(exc.value)
    assert "operations.assemblies" in str(exc.value)


def test_lagged_friction_needs_rk4_and_rk4_the_compiled_engine() -> None:
    """Lagged friction needs the fixed step; the coupled engine (the breaker's exact
    one) has no fixed step: RK4 there is refused with the engine to use."""
    mech = td.load_model("vacuum-breaker")
    with pytest.raises(ModelError, match="lagged"):
        td.simulate(mech, "close", friction="lagged")
    with pytest.raises(ModelError, match="runs on the compiled engine"):
        td.simulate(mech, "close", integrator=td.RK4(), engine="coupled")
