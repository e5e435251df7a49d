"""[groups.NAME]: elements defined once and repeated.  The reference breaker written
with one pole group is the same Mechanism as the file written out in full (kept in
tests/data), and closes with the same numbers bit for bit; a group's errors name the
group and the instance; offsets move the template's geometry (checked by hand)."""

from __future__ import annotations

import copy
import dataclasses
import tomllib
from pathlib import Path
from typing import Any

import pytest

import toggledyn as td
from toggledyn.breaker.results import breaker_results
from toggledyn.errors import ModelError
from toggledyn.model.groups import expand_groups
from toggledyn.model.loader import model_from_dict

FLAT = Path(__file__).resolve().parents[1] / "data" / "vacuum-breaker-flat.toml"


def _grouped() -> dict[str, Any]:
    return tomllib.loads(td.example_path("vacuum-breaker").read_text(encoding="utf-8"))


def test_reference_model_is_the_same_mechanism() -> None:
    old, new = td.load_model(FLAT), td.load_model("vacuum-breaker")
    flat_text = FLAT.read_text(encoding="utf-8")
    new_text = td.example_path("vacuum-breaker").read_text(encoding="utf-8")
    assert "[groups.pole]" in new_text
    assert "[groups" not in flat_text
    print(f"reference model: {len(flat_text.splitlines())} lines written out, "
          f"{len(new_text.splitlines())} with [groups.pole]")
    for f in dataclasses.fields(td.Mechanism):
        a, b = getattr(old, f.name), getattr(new, f.name)
        if isinstance(a, tuple):  # element by element, in the same order
            assert len(a) == len(b), f.name
            for x, y in zip(a, b, strict=True):
                assert x == y, (f.name, x, y)
        elif f.name == "ground":
            assert list(a.items()) == list(b.items())
        else:
            assert a == b, f.name
    assert old == new
    assert [b.name for b in new.bodies][-3:] == ["pole1", "pole2", "pole3"]
    assert [p.touch for p in new.breaker.poles] == ["fixed1", "fixed2", "fixed3"]


def test_reference_model_closes_with_the_same_numbers() -> None:
    from toggledyn.dynamics import engine

    old, new = td.load_model(FLAT), td.load_model("vacuum-breaker")
    # each model from scratch: its own tables, not the other's from the process's cache
    engine._TABLES.clear()
    ra = td.simulate(old, "close")
    engine._TABLES.clear()
    rb = td.simulate(new, "close")
    assert ra.settings["engine"] == rb.settings["engine"]
    assert (ra.t == rb.t).all()
    for k in ("joint.guide1.coordinate", "assembly.crank_pivot.theta", "energy.kinetic"):
        assert (ra[k] == rb[k]).all(), k
    ba, bb = breaker_results(ra, old), breaker_results(rb, new)
    for q in ("closing_time_s", "time_to_latched_s", "contact_speed_at_touch_m_s", "wipe_m",
              "contact_force_N", "bounce_count", "closure_residual_rel"):
        assert getattr(ba, q) == getattr(bb, q), q
    assert ba.ledger.released == bb.ledger.released
    assert ba.closed
    assert ba.latched


def _one_pole(**group: Any) -> dict[str, Any]:
    """The reference model with only its pole group changed by ``group``."""
    d = _grouped()
    d["groups"]["pole"].update(group)
    return d


def test_offsets_move_the_template_geometry() -> None:
    d = _one_pole(offset=["40 mm", "-5 mm"])
    flat, origin = expand_groups(d)
    assert origin["bodies.pole3"] == "groups.pole (instance 3)"
    # by hand: instance k (from 0) moves by k * (0.04, -0.005) m
    assert flat["ground"]["G1"] == [0.16, 0.04]
    assert flat["ground"]["G3"] == pytest.approx([0.16 + 0.08, 0.04 - 0.01], abs=1e-15)
    assert flat["bodies"]["pole2"]["cg"] == pytest.approx([0.20, -0.005], abs=1e-15)
    assert flat["bodies"]["pole2"]["points"]["hook"] == pytest.approx([0.20, -0.058],
                                                                    abs=1e-15)
    assert flat["springs"]["contact2"]["a"] == "shaft.E"  # outside the template: not moved
    d2 = _one_pole(offsets=[["0 mm", "0 mm"], ["1 cm", "0 mm"], ["0 mm", "2 mm"]])
    d2["groups"]["pole"].pop("offset")
    flat2, _ = expand_groups(d2)
    assert flat2["ground"]["F2"] == pytest.approx([0.17, 0.05], abs=1e-15)
    assert flat2["ground"]["F3"] == pytest.approx([0.16, 0.052], abs=1e-15)
    # count = 3 is instances 1, 2, 3; names may be words
    d3 = _one_pole(count=3)
    d3["groups"]["pole"].pop("instances")
    assert td.model_from_dict(d3) == td.load_model("vacuum-breaker")
    assert expand_groups(d)[0] != d  # the caller's dict is left as it was
    assert "groups" in d


def test_named_instances() -> None:
    d = _grouped()
    d["groups"]["pole"]["instances"] = ["a", "b", "c"]
    for op in d["operations"]:
        op["output"] = "joint.guidea.coordinate"
    mech = model_from_dict(d)
    assert [p.name for p in mech.breaker.poles] == ["polea", "poleb", "polec"]
    assert {"cagea", "fixedc"} <= {c.name for c in mech.contacts}


def _edit(change: Any) -> dict[str, Any]:
    d = copy.deepcopy(_grouped())
    change(d["groups"]["pole"], d)
    return d


@pytest.mark.parametrize(("change", "words"), [
    # a name clash with the model file's own elements, and between instances
    (lambda g, d: d["bodies"].update(pole2=d["bodies"]["crank"]),
     ["groups.pole (instance 2)", "bodies.pole2 is already defined by the model file"]),
    (lambda g, d: g["springs"].update(contact=g["springs"].pop("contact{i}")),
     ["groups.pole (instance 2)", "springs.contact is already defined by groups.pole "
      "(instance 1)", "{i}"]),
    # an offset with a wrong unit
    (lambda g, d: g.update(offset=["40 deg", "0 mm"]), ["groups.pole.offset[0]", "length"]),
    (lambda g, d: g.update(offset=["40 mm"]), ["groups.pole.offset", "[x, y]"]),
    # a template referencing an unknown point, body, contact
    (lambda g, d: g["springs"]["contact{i}"].update(b="pole{i}.sea"),
     ["groups.pole (instance 1): springs.contact1.b", "'pole1.sea'", "seat"]),
    (lambda g, d: g["joints"]["guide{i}"].update(guide="ground.H{i}"),
     ["groups.pole (instance 1): joints.guide1.guide", "no ground point"]),
    (lambda g, d: g["breaker"]["poles"]["pole{i}"].update(touch="fxd{i}"),
     ["groups.pole (instance 1): breaker.poles.pole1.touch", "fxd1"]),
    (lambda g, d: g["contacts"]["cage{i}"].update(b="shaf.E"),
     ["contacts.cage1.b", "no body"]),
    # a bad value inside the template: the loader's error, with the group and instance
    (lambda g, d: g["bodies"]["pole{i}"].update(mass="1.2 m"),
     ["bodies.pole1.mass (from groups.pole (instance 1))"]),
    (lambda g, d: g.update(count=3), ["either instances", "count"]),
    (lambda g, d: g.update(instances=[1, 1]), ["instance 1 is listed twice"]),
    (lambda g, d: g.update(colour="red"), ["groups.pole", "colour"]),
    (lambda g, d: g["springs"].update({"x{j}": {}}), ["placeholder '{j}'", "{i}"]),
    (lambda g, d: g.update(offsets=[["0 mm", "0 mm"]]), ["offset", "not both"]),
    (lambda g, d: g.update(offsets=[["0 mm", "0 mm"]], offset=None) or g.pop("offset"),
     ["groups.pole.offsets", "one [x, y] per instance (3)"]),
])
def test_group_errors_name_the_group_and_instance(change: Any, words: list[str]) -> None:
    d = _edit(change)
    with pytest.raises(ModelError) as exc:
        model_from_dict(d)
    msg = str(exc.value)
    for w in words:
        assert w in msg, msg
