"""Groups of elements defined once and repeated: ``[groups.NAME]`` in a model file.

A group holds a *template* — tables laid out like the model file's own sections
(``ground``, ``bodies``, ``joints``, ``springs``, ``torsion_springs``, ``loads``,
``dampers``, ``rotary_dampers``, ``hard_stops``, ``contacts`` and ``breaker.poles``) —
and the instances it is repeated for:

* ``instances = [1, 2, 3]`` (numbers or names) or ``count = 3`` (instances 1 … 3);
  ``{i}`` in any name or text of the template becomes the instance (``"pole{i}"`` →
  ``pole1``; ``"pole{i}.seat"`` → ``pole1.seat``);
* ``offset = ["40 mm", "0 mm"]``: instance *k* (from 0) is shifted by *k* times it, or
  ``offsets = [[x, y], …]``, one shift per instance (lengths); the shift moves the
  template's ground points and its bodies' ``cg``, ``points`` and ``pose`` position,
  nothing else (a reference to an element outside the template stays where it is).

:func:`expand_groups` turns the groups into ordinary elements before the model is read:
each section gets, after its own entries, the template's entries instance by instance,
so a model written with a group is the same :class:`~toggledyn.model.elements.Mechanism`
as the one written out in full.  Errors name the group and the instance.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

from toggledyn.errors import ModelError
from toggledyn.model.units import shown, to_si

#: the sections a template may hold, in the order the loader reads them
SECTIONS = ("ground", "bodies", "joints", "springs", "torsion_springs", "loads", "dampers",
            "rotary_dampers", "hard_stops", "contacts", "breaker")
_GROUP_KEYS = {"instances", "count", "offset", "offsets", "description", *SECTIONS}
_PLACEHOLDER = re.compile(r"\{(\w*)\}")
#: keys holding a reference "BODY.POINT", by section
_POINT_REFS = {"joints": ("a", "b", "guide", "slider"), "springs": ("a", "b"),
               "dampers": ("a", "b"), "contacts": ("a", "b"), "loads": ("point",)}
_MAX_INSTANCES = 1000


def _where(group: str, inst: Any) -> str:
    return f"groups.{group} (instance {inst})"


def _subst(value: Any, inst: Any, where: str) -> Any:
    """``value`` with ``{i}`` replaced by the instance in every text, recursively."""
    if isinstance(value, str):
        for m in _PLACEHOLDER.finditer(value):
            if m.group(1) != "i":
                raise ModelError(f"unknown placeholder {m.group(0)!r} in {shown(value)}: the "
                                 "instance is written {i}", where)
        return value.replace("{i}", str(inst))
    if isinstance(value, Mapping):
        return {_subst(k, inst, where): _subst(v, inst, where) for k, v in value.items()}
    if isinstance(value, list):
        return [_subst(v, inst, where) for v in value]
    return value


def _shift(value: Any, d: float, where: str) -> Any:
    """A coordinate shifted by ``d`` m (unchanged when ``d`` is 0)."""
    if d == 0.0:
        return value
    return to_si(value, "length", where) + d


def _shift_xy(value: Any, off: tuple[float, float], where: str) -> Any:
    if off == (0.0, 0.0):
        return value
    if not isinstance(value, list) or len(value) not in (2, 3):
        raise ModelError(f"expected [x, y] to shift by the group's offset, got {shown(value)}",
                         where)
    out = [_shift(value[0], off[0], f"{where}[0]"), _shift(value[1], off[1], f"{where}[1]")]
    return out + list(value[2:])


def _instances(group: str, g: Mapping[str, Any]) -> list[Any]:
    w = f"groups.{group}"
    if ("instances" in g) == ("count" in g):
        raise ModelError("give either instances = [1, 2, 3] (the values of {i}) or count = 3",
                         w)
    if "count" in g:
        n = g["count"]
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= _MAX_INSTANCES:
            raise ModelError(f"count must be a whole number from 1 to {_MAX_INSTANCES}, got "
                             f"{shown(n)}", w + ".count")
        return list(range(1, n + 1))
    inst = g["instances"]
    if (not isinstance(inst, list) or not 1 <= len(inst) <= _MAX_INSTANCES or not all(
            isinstance(v, int | str) and not isinstance(v, bool) for v in inst)):
        raise ModelError("instances must be a list of whole numbers or names, e.g. [1, 2, 3] "
                         f"or ['a', 'b'], got {shown(inst)}", w + ".instances")
    seen: set[str] = set()
    for v in inst:
        if str(v) in seen:
            raise ModelError(f"instance {v!r} is listed twice", w + ".instances")
        seen.add(str(v))
    return list(inst)


def _offsets(group: str, g: Mapping[str, Any], n: int) -> list[tuple[float, float]]:
    w = f"groups.{group}"
    if "offset" in g and "offsets" in g:
        raise ModelError("give either offset (a step per instance) or offsets (one per "
                         "instance), not both", w)

    def xy(v: Any, where: str) -> tuple[float, float]:
        if not isinstance(v, list) or len(v) != 2:
            raise ModelError(f"expected a shift [x, y] such as ['40 mm', '0 mm'], got "
                             f"{shown(v)}", where)
        return (to_si(v[0], "length", where + "[0]"), to_si(v[1], "length", where + "[1]"))

    if "offsets" in g:
        offs = g["offsets"]
        if not isinstance(offs, list) or len(offs) != n:
            raise ModelError(f"offsets must list one [x, y] per instance ({n}), got "
                             f"{shown(offs)}", w + ".offsets")
        return [xy(v, f"{w}.offsets[{k}]") for k, v in enumerate(offs)]
    step = xy(g["offset"], w + ".offset") if "offset" in g else (0.0, 0.0)
    return [(k * step[0], k * step[1]) for k in range(n)]


def _place(section: str, name: str, entry: Any, off: tuple[float, float], where: str) -> Any:
    """A template entry moved by ``off`` (m): ground points, bodies' cg, points, pose."""
    if section == "ground":
        return _shift_xy(entry, off, f"{where}: ground.{name}")
    if section != "bodies" or off == (0.0, 0.0) or not isinstance(entry, Mapping):
        return entry
    w = f"{where}: bodies.{name}"
    body = dict(entry)
    if "cg" in body:
        body["cg"] = _shift_xy(body["cg"], off, w + ".cg")
    if "pose" in body:
        body["pose"] = _shift_xy(body["pose"], off, w + ".pose")
    if isinstance(body.get("points"), Mapping):
        body["points"] = {k: _shift_xy(v, off, f"{w}.points.{k}")
                          for k, v in body["points"].items()}
    return body


def expand_groups(data: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, str]]:
    """The model file's contents with every ``[groups.NAME]`` written out, and where each
    element came from (``"bodies.pole2"`` → ``"groups.pole (instance 2)"``)."""
    groups = data.get("groups")
    if groups is None:
        return dict(data), {}
    if not isinstance(groups, Mapping) or not all(isinstance(v, Mapping)
                                                  for v in groups.values()):
        raise ModelError("groups must be tables [groups.NAME] of a template and its "
                         "instances", "groups")
    out: dict[str, Any] = {k: v for k, v in data.items() if k != "groups"}
    for sec in SECTIONS:  # copies: the caller's tables are not changed
        if isinstance(out.get(sec), Mapping):
            out[sec] = dict(out[sec])
    if isinstance(out.get("breaker"), Mapping) and isinstance(out["breaker"].get("poles"),
                                                                Mapping):
        out["breaker"]["poles"] = dict(out["breaker"]["poles"])
    origin: dict[str, str] = {}
    made: list[tuple[str, str, dict[str, Any], str]] = []  # section, name, entry, where
    for gname, g in groups.items():
        wg = f"groups.{gname}"
        unknown = set(g) - _GROUP_KEYS
        if unknown:
            raise ModelError(f"unknown key(s) {', '.join(sorted(unknown))}; a group holds "
                             f"instances or count, offset or offsets, and template sections "
                             f"{', '.join(SECTIONS)}", wg)
        if not any(s in g for s in SECTIONS):
            raise ModelError(f"the group has no template: give at least one of "
                             f"{', '.join(SECTIONS)}, e.g. [{wg}.bodies.\"pole{{i}}\"]", wg)
        insts = _instances(gname, g)
        offs = _offsets(gname, g, len(insts))
        br = g.get("breaker")
        if br is not None and (not isinstance(br, Mapping) or set(br) - {"poles"}):
            raise ModelError("a group's breaker table holds poles only ([groups.NAME.breaker."
                             "poles.\"pole{i}\"]); the closing and opening operations are "
                             "the model's", wg + ".breaker")
        for inst, off in zip(insts, offs, strict=True):
            w = _where(gname, inst)
            for sec in SECTIONS:
                tmpl = g.get(sec)
                if tmpl is None:
                    continue
                if sec == "breaker":
                    tmpl = tmpl.get("poles", {})
                if not isinstance(tmpl, Mapping):
                    raise ModelError(f"{sec} must be a table of named entries", f"{w}: {sec}")
                key = "breaker.poles" if sec == "breaker" else sec
                for raw_name, entry in tmpl.items():
                    name = _subst(raw_name, inst, f"{w}: {key}")
                    entry = _place(sec, name, _subst(entry, inst, f"{w}: {key}.{name}"), off, w)
                    if sec == "breaker":
                        target = out.setdefault("breaker", {})
                        if not isinstance(target, Mapping):
                            raise ModelError("breaker must be a table", "breaker")
                        table = target.setdefault("poles", {})
                    else:
                        table = out.setdefault(sec, {})
                    if not isinstance(table, dict):
                        raise ModelError(f"expected a table of named entries, got "
                                         f"{shown(table)}", key)
                    if name in table:
                        first = origin.get(f"{key}.{name}", "the model file")
                        raise ModelError(
                            f"{key}.{name} is already defined by {first}; give the template's "
                            f"names a pattern with {{i}} such as {raw_name.split('{')[0] or 'x'}"
                            "{i}, or rename one", w)
                    table[name] = entry
                    origin[f"{key}.{name}"] = w
                    made.append((sec, name, entry, w))
    _check_references(out, made)
    return out, origin


def _check_references(data: Mapping[str, Any], made: list[tuple[str, str, Any, str]]) -> None:
    """Every point, joint or contact a group's element names exists (after expansion),
    or an error naming the group, the instance and the element."""
    ground = data.get("ground", {}) if isinstance(data.get("ground"), Mapping) else {}
    bodies = data.get("bodies", {}) if isinstance(data.get("bodies"), Mapping) else {}
    joints = data.get("joints", {}) if isinstance(data.get("joints"), Mapping) else {}
    touch = set()
    for sec in ("contacts", "hard_stops"):
        if isinstance(data.get(sec), Mapping):
            touch |= set(data[sec])

    def point(ref: Any, where: str) -> None:
        if not isinstance(ref, str) or ref.count(".") != 1:
            return  # the loader names a malformed reference
        body, pt = ref.split(".")
        if body == "ground":
            if pt not in ground:
                raise ModelError(f"{ref!r} names no ground point; ground points are: "
                                 f"{', '.join(ground) or 'none'}", where)
            return
        b = bodies.get(body)
        if b is None:
            raise ModelError(f"{ref!r} names no body; bodies are: {', '.join(bodies)}", where)
        pts = b.get("points", {}) if isinstance(b, Mapping) else {}
        if isinstance(pts, Mapping) and pt not in pts:
            raise ModelError(f"{ref!r}: body {body!r} has no point {pt!r}; its points are: "
                             f"{', '.join(pts) or 'none'}", where)

    for sec, name, entry, w in made:
        if not isinstance(entry, Mapping):
            continue
        where = f"{w}: {'breaker.poles' if sec == 'breaker' else sec}.{name}"
        for k in _POINT_REFS.get(sec, ()):
            if k in entry:
                point(entry[k], f"{where}.{k}")
        if sec in ("torsion_springs", "rotary_dampers") and isinstance(entry.get("joint"), str) \
                and entry["joint"] not in joints:
            raise ModelError(f"joint {entry['joint']!r} is not a joint of the model",
                             where + ".joint")
        if sec == "breaker":
            t = entry.get("touch")
            if isinstance(t, str) and t not in touch:
                raise ModelError(f"touch {t!r} names no contact or hard stop; there are: "
                                 f"{', '.join(sorted(touch)) or 'none'}", where + ".touch")
            tr = entry.get("travel")
            if isinstance(tr, str) and tr.startswith("joint.") and tr.count(".") == 2 \
                    and tr.split(".")[1] not in joints:
                raise ModelError(f"travel {tr!r} names no joint", where + ".travel")
