"""The table recorder against the exact recorder, on the same kernel run.

A compiled run's channels are recorded by the kernel itself from the tables
(:func:`toggledyn.dynamics._kernel.record_samples`: the force, contact, friction,
reaction and latch quantities it integrates, at the recorded samples).  The reference is
the coupled engine's recorder (``recorder="exact"``), which solves the exact position
and the kinetostatics at every sample in Python — a second, independent evaluation of
every channel.  On every bundled example, with friction, impacts, stalls, latching and
contacts, the two must give the same channels in the same order and agree to 1e-7 of
each channel family's scale (in fact to the tables' accuracy, a few 1e-9; the stiff
cage contacts of the breaker to about 4e-8 of their energy).
"""

from __future__ import annotations

import numpy as np
import pytest

import toggledyn as td
from toggledyn.dynamics import trajectory
from toggledyn.dynamics.engine import tables_for
from toggledyn.dynamics.trajectory import result_of

CASES = [("fourbar-toggle", None, "off"), ("slider-crank-toggle", None, "coupled"),
         ("toggle-clamp", None, "coupled"), ("vacuum-breaker", "close", "coupled"),
         ("vacuum-breaker", "open", "coupled")]


def _family(name: str) -> str:
    """Channels compared on one scale: the same kind of quantity in the same unit."""
    parts = name.split(".")
    if name in ("drive_reaction", "M_friction", "M") or (parts[0] == "assembly"
                                                         and parts[-1] == "M"):
        return "moment"
    if parts[0] == "energy" or parts[-1] in ("energy", "kinetic", "dissipated"):
        return "energy"
    return f"{parts[0]}.{parts[-1]}"


@pytest.mark.parametrize(("model", "operation", "friction"), CASES)
def test_table_recorder_matches_the_exact_recorder(model: str, operation: str | None,
                                                   friction: str) -> None:
    mech = td.load_model(model)
    op = mech.operation(operation) if operation else mech.operations[0]
    out = op.output
    tab = tables_for(mech, op.name, friction=friction,
                     channels=(out,) if out not in (None, "theta") else ())
    p = tab.start(mech)._replace(rtol=1e-9, atol=1e-11)
    run = tab.run(p, record=4096)
    got = result_of(tab, run, tab.co, n_out=101, friction=friction)
    ref = result_of(tab, run, tab.co, n_out=101, friction=friction, recorder="exact")
    assert got.settings["recorded_by"] == "table"
    assert ref.settings["recorded_by"] == "exact"
    assert list(got.channels) == list(ref.channels)
    np.testing.assert_array_equal(got.t, ref.t)
    scale: dict[str, float] = {}
    for name, v in ref.channels.items():
        f = _family(name)
        scale[f] = max(scale.get(f, 0.0), float(np.max(np.abs(v))))
    for name, v in ref.channels.items():
        tol = 1e-7 * scale[_family(name)] + 1e-15
        err = float(np.max(np.abs(got.channels[name] - v)))
        assert err <= tol, f"{name}: {err:.3g} > {tol:.3g}"
    # the recorder moves the numbers that matter: reactions, friction loads, latch load
    assert any(n.startswith("reaction.") and np.ptp(v) > 1.0 for n, v in ref.channels.items())
    if friction != "off":
        assert any(n.startswith("friction.") and n.endswith(".load") and np.ptp(v) > 0
                   for n, v in ref.channels.items())


#: joint elements on moving joints and a linear damper, which the bundled examples do
#: not have (their torsion spring sits on the locked latch)
EXTRA = """
[torsion_springs.knee]
joint = "B"
stiffness = "0.05 N*m/rad"
preload = "0.01 N*m"

[rotary_dampers.rocker_damper]
joint = "C"
damping = "2e-4 N*m*s/rad"

[dampers.crank_damper]
a = "ground.S"
b = "crank.B"
damping = "0.05 N*s/m"
"""


def test_joint_elements_and_dampers_are_recorded_as_the_exact_recorder_does(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from toggledyn.examples import example_path

    text = example_path("fourbar-toggle").read_text().replace("[[operations]]",
                                                              EXTRA + "\n[[operations]]", 1)
    path = tmp_path / "fourbar-elements.toml"
    path.write_text(text)
    mech = td.load_model(path)
    op = mech.operations[0]
    tab = tables_for(mech, op.name, friction="coupled", channels=(op.output,))
    run = tab.run(tab.start(mech)._replace(rtol=1e-9, atol=1e-11), record=4096)
    got = result_of(tab, run, tab.co, n_out=101)
    ref = result_of(tab, run, tab.co, n_out=101, recorder="exact")
    assert list(got.channels) == list(ref.channels)
    for name in ("spring.knee.length", "spring.knee.force", "energy.element.knee",
                 "spring.rocker_damper.force", "spring.crank_damper.force",
                 "spring.crank_damper.length", "energy.dissipated", "reaction.B.x",
                 "friction.C.load", "energy.closure"):
        v = ref.channels[name]
        # the books' residual is rounding: on the scale of the energies it closes
        s = float(np.max(np.abs(ref.channels["energy.total" if name == "energy.closure"
                                             else name])))
        assert np.ptp(v) > 0, name
        np.testing.assert_allclose(got.channels[name], v, rtol=0, atol=1e-7 * s + 1e-13,
                                   err_msg=name)


def test_the_recorder_is_declared_and_a_bad_one_refused() -> None:
    mech = td.load_model("fourbar-toggle")
    tab = tables_for(mech, mech.operations[0].name, friction="off")
    assert trajectory.recorder_refusal(tab, "exact") is not None
    with pytest.raises(ValueError, match="recorder must be one of"):
        trajectory.recorder_refusal(tab, "fast")
