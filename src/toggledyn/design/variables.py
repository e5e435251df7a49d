"""Design variables addressed by a path into the model, and model variants.

A path names one number of a :class:`~toggledyn.model.elements.Mechanism` the way a
model file spells it:

* ``bodies.crank.mass``, ``bodies.crank.inertia``, ``bodies.crank.cg[0]``,
  ``bodies.crank.points.B[1]``, ``bodies.crank.pose[2]``;
* ``ground.S[0]``;
* ``joints.A.pin_radius``, ``joints.A.mu``, ``joints.guide.length``;
* ``springs.drive.stiffness`` (also ``free_length``, ``preload``, ``gap``),
  ``torsion_springs.handle_spring.stiffness``, ``loads.push.fx``,
  ``dampers.d.damping``, ``hard_stops.handle_stop.restitution``;
* ``contacts.fixed1.stiffness`` (also ``restitution``, ``exponent``, ``clearance``; a
  contact stiffness is taken in SI, N/mⁿ);
* ``operations.snap.theta0`` (also ``omega0``, ``t_end``, ``offset``);
* ``gravity[1]``.

:func:`variant` returns a new, validated mechanism with some of them changed; the
original is never modified (descriptions are frozen).
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from typing import Any

from toggledyn.errors import ModelError
from toggledyn.model.elements import (
    Damper,
    Force,
    Mechanism,
    RotaryDamper,
    Spring,
    Torque,
    TorsionSpring,
)
from toggledyn.model.units import to_si

_PATH = re.compile(r"^([a-z_]+)"                      # table
                   r"(?:\.([A-Za-z0-9_\-]+))?"          # element name
                   r"(?:\.([a-z_][a-z0-9_]*))?"          # field
                   r"(?:\.([A-Za-z0-9_\-]+))?"          # point name
                   r"(?:\[(\d)\])?$")                    # component

_FORCE_TABLES: dict[str, tuple[type, ...]] = {
    "springs": (Spring,), "torsion_springs": (TorsionSpring,), "loads": (Force, Torque),
    "dampers": (Damper,), "rotary_dampers": (RotaryDamper,)}

#: the unit dimension of each field, for values given with units
_DIMENSIONS = {
    "mass": "mass", "inertia": "inertia", "cg": "length", "points": "length",
    "pin_radius": "length", "mu": "dimensionless", "mu_static": "dimensionless",
    "length": "length", "stiffness": "stiffness", "free_length": "length",
    "preload": "force", "gap": "length", "fx": "force", "fy": "force", "torque": "torque",
    "damping": "damping", "restitution": "dimensionless", "rest_speed": "velocity",
    "wave_speed": "velocity", "radius": "length", "t_end": "time",
    "free_angle": "angle", "gravity": "acceleration", "ground": "length"}


@dataclass(frozen=True)
class DesignVariable:
    """A design variable: a model ``path``, its bounds (SI), and a display ``unit``."""

    path: str
    lower: float
    upper: float
    unit: str = ""

    def __post_init__(self) -> None:
        if not self.lower < self.upper:
            raise ModelError(f"lower bound {self.lower!r} must be below upper {self.upper!r}",
                             f"design variable {self.path}")


def _split(path: str) -> tuple[str, str | None, str | None, str | None, int | None]:
    m = _PATH.match(path)
    if not m:
        raise ModelError(f"cannot read the path {path!r}; write e.g. 'springs.drive.stiffness'"
                         " or 'bodies.crank.points.B[0]'", "design variable")
    table, name, fld, sub, idx = m.groups()
    return table, name, fld, sub, (int(idx) if idx is not None else None)


def _element(mech: Mechanism, table: str, name: str | None, path: str) -> Any:
    items: tuple[Any, ...]
    if table == "bodies":
        items = mech.bodies
    elif table == "joints":
        items = mech.joints
    elif table in _FORCE_TABLES:
        items = tuple(f for f in mech.forces if isinstance(f, _FORCE_TABLES[table]))
    elif table == "hard_stops":
        items = mech.hard_stops
    elif table == "contacts":
        items = mech.contacts
    elif table == "operations":
        items = mech.operations
    else:
        raise ModelError(f"unknown table {table!r} in {path!r}", "design variable")
    for it in items:
        if it.name == name:
            return it
    known = ", ".join(it.name for it in items) or "none"
    raise ModelError(f"no {table} element named {name!r} in {path!r}; there are: {known}",
                     "design variable")


def _check_field(obj: Any, fld: str | None, path: str) -> str:
    names = {f.name for f in fields(obj)}
    if fld is None or fld not in names or fld == "name":
        raise ModelError(f"{path!r}: {type(obj).__name__} has no numeric field {fld!r}; "
                         f"fields: {', '.join(sorted(names - {'name'}))}", "design variable")
    return fld


def get_value(mech: Mechanism, path: str) -> float:
    """The current value (SI) of the number at ``path``; a path that names no number of
    the model (a text field, a component out of range) is a :class:`ModelError`."""
    if not isinstance(path, str) or len(path) > 200:
        raise ModelError(f"expected a path such as 'springs.drive.stiffness', got "
                         f"{type(path).__name__} {str(path)[:60]!r}"
                         + (f" ({len(path)} characters)" if isinstance(path, str) else ""),
                         "design variable")
    try:
        value = _get_value(mech, path)
    except (IndexError, KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, ModelError):
            raise
        raise ModelError(f"{path[:80]!r} names no number of the model (a text field, a "
                         "table or a component out of range); write e.g. "
                         "'springs.drive.stiffness' or 'bodies.crank.points.B[0]'",
                         "design variable") from None
    return value


def _get_value(mech: Mechanism, path: str) -> float:
    table, name, fld, sub, idx = _split(path)
    if table == "gravity":
        return float(mech.gravity[idx if idx is not None else 1])
    if table == "ground":
        if name not in mech.ground or idx is None:
            raise ModelError(f"{path!r}: give a ground point and a component, e.g. "
                             "'ground.S[0]'", "design variable")
        return float(mech.ground[name][idx])
    obj = _element(mech, table, name, path)
    fld = _check_field(obj, fld, path)
    val = getattr(obj, fld)
    if fld == "points":
        if sub is None or sub not in val or idx is None:
            raise ModelError(f"{path!r}: write points.NAME[i]", "design variable")
        return float(val[sub][idx])
    if isinstance(val, tuple):
        if idx is None:
            raise ModelError(f"{path!r}: {fld} is a vector; add a component such as [0]",
                             "design variable")
        return float(val[idx])
    if val is None:
        raise ModelError(f"{path!r} is not set in this model", "design variable")
    return float(val)


def _with(obj: Any, fld: str, sub: str | None, idx: int | None, value: float, path: str) -> Any:
    cur = getattr(obj, fld)
    if fld == "points":
        pts = dict(cur)
        p = list(pts[sub])
        p[idx] = value  # type: ignore[index]
        pts[sub] = tuple(p)  # type: ignore[index]
        return replace(obj, points=pts)
    if isinstance(cur, tuple):
        v = list(cur)
        v[idx] = value  # type: ignore[index]
        return replace(obj, **{fld: tuple(v)})
    return replace(obj, **{fld: value})


def variant(mech: Mechanism, changes: Mapping[str, Any]) -> Mechanism:
    """A new mechanism with the numbers at the given paths replaced.

    Values are SI numbers or strings with units (``"1.2 kN/m"``).  The result is
    validated like any model; ``mech`` is unchanged.
    """
    out = mech
    for path, raw in changes.items():
        table, name, fld, sub, idx = _split(path)
        get_value(out, path)  # checks the path and its component
        dim = _DIMENSIONS.get(fld or table, "dimensionless")
        if table == "operations" and fld in ("theta0", "omega0", "offset"):
            from toggledyn.model.elements import Prismatic

            sliding = isinstance(out.joint(_element(out, table, name, path).coordinate),
                                 Prismatic)
            dim = {("theta0", False): "angle", ("offset", False): "angle",
                   ("omega0", False): "angular_velocity", ("theta0", True): "length",
                   ("offset", True): "length", ("omega0", True): "velocity"}[(fld, sliding)]
        if table in ("bodies",) and fld == "pose":
            dim = "angle" if idx == 2 else "length"
        if table == "torsion_springs":
            dim = {"stiffness": "rotational_stiffness", "preload": "torque",
                   "free_angle": "angle"}.get(fld or "", dim)
        if table == "rotary_dampers" and fld == "damping":
            dim = "rotational_damping"
        if table == "hard_stops" and fld in ("min", "max", "rest_speed"):
            from toggledyn.model.loader import _channel_dimension

            hs = _element(out, table, name, path)
            cdim = _channel_dimension(hs.output, "angle", "angular_velocity",
                                      list(out.forces), {j.name: j for j in out.joints})
            dim = cdim if fld != "rest_speed" else (
                "velocity" if cdim == "length" else "angular_velocity")
        if table == "contacts" and fld in ("clearance",):
            dim = "length"
        value = to_si(raw, dim, f"design variable {path}")
        if table == "gravity":
            g = list(out.gravity)
            g[idx if idx is not None else 1] = value
            out = replace(out, gravity=tuple(g))
            continue
        if table == "ground":
            ground = dict(out.ground)
            p = list(ground[name])  # type: ignore[index]
            p[idx] = value  # type: ignore[index]
            ground[name] = tuple(p)  # type: ignore[index]
            out = replace(out, ground=ground)
            continue
        obj = _element(out, table, name, path)
        new = _with(obj, fld, sub, idx, value, path)  # type: ignore[arg-type]
        if table == "bodies":
            out = replace(out, bodies=tuple(new if b is obj else b for b in out.bodies))
        elif table == "joints":
            out = replace(out, joints=tuple(new if j is obj else j for j in out.joints))
        elif table == "hard_stops":
            out = replace(out, hard_stops=tuple(new if h is obj else h
                                                for h in out.hard_stops))
        elif table == "contacts":
            out = replace(out, contacts=tuple(new if c is obj else c for c in out.contacts))
        elif table == "operations":
            out = replace(out, operations=tuple(new if o is obj else o
                                                for o in out.operations))
        else:
            out = replace(out, forces=tuple(new if f is obj else f for f in out.forces))
    return out


def _file_slot(data: dict[str, Any], path: str) -> tuple[Any, Any]:
    """(container, key) of the number at ``path`` in a parsed model file; KeyError,
    IndexError, TypeError or StopIteration when the file does not spell it."""
    table, name, fld, sub, idx = _split(path)
    if table in ("gravity", "ground"):
        holder = data[table] if table == "gravity" else data["ground"][name]
        i = idx if idx is not None else 1
        holder[i]
        return holder, i
    group = data[table]
    item = (next(x for x in group if x.get("name") == name) if isinstance(group, list)
            else group[name])
    if fld == "points":
        holder = item["points"][sub]
        holder[idx]
        return holder, idx
    if idx is not None:
        holder = item[fld]
        holder[idx]
        return holder, idx
    if not isinstance(item, dict) or fld is None:
        raise KeyError(path)
    return item, fld


def file_spells(data: dict[str, Any], path: str) -> bool:
    """Whether the parsed model file ``data`` holds the number at ``path`` as a value of
    its own (not, e.g., made by a ``[groups.NAME]`` template)."""
    try:
        _file_slot(data, path)
    except (KeyError, IndexError, TypeError, StopIteration):
        return False
    return True


def set_in_file_data(data: dict[str, Any], path: str, value: float) -> None:
    """Set the number at ``path`` to ``value`` (SI, written as a plain number) in a
    parsed model file ``data`` (the dict ``tomllib`` returns), in place: the same
    path grammar as :func:`get_value`, with named elements found in their table
    (``[springs.drive]``) or in an array of tables by ``name`` (``[[operations]]``).
    Raises :class:`ModelError` when the file does not spell the path (see
    :func:`file_spells`)."""
    try:
        holder, key = _file_slot(data, path)
    except (KeyError, IndexError, TypeError, StopIteration):
        raise ModelError(f"the model file does not spell {path!r} as a value of its own; "
                         "it cannot be written back", "fitted model file") from None
    holder[key] = float(value)


def changed_paths(base: Mechanism, fitted: Mechanism) -> dict[str, float]:
    """Every number of the model (by :mod:`toggledyn.design.variables` path) whose value
    differs between ``base`` and ``fitted``: what the fitted parameters changed,
    pseudo-variables expanded into the fields they scale."""
    out: dict[str, float] = {}
    candidates: list[str] = []
    fields = {"joints": ("mu", "mu_static", "pin_radius", "viscous", "length"),
              "springs": ("stiffness", "preload", "free_length", "gap"),
              "torsion_springs": ("stiffness", "preload", "free_angle"),
              "dampers": ("damping",), "rotary_dampers": ("damping",),
              "hard_stops": ("restitution", "min", "max", "rest_speed"),
              "contacts": ("stiffness", "restitution", "exponent", "clearance", "rest_speed"),
              "bodies": ("mass", "inertia")}
    for table, names in fields.items():
        if table == "joints":
            items = [j.name for j in base.joints]
        elif table in _FORCE_TABLES:
            items = [f.name for f in base.forces if isinstance(f, _FORCE_TABLES[table])]
        elif table == "hard_stops":
            items = [h.name for h in base.hard_stops]
        elif table == "contacts":
            items = [c.name for c in base.contacts]
        else:
            items = [b.name for b in base.bodies]
        candidates += [f"{table}.{nm}.{f}" for nm in items for f in names]
    for b in base.bodies:
        candidates += [f"bodies.{b.name}.cg[{i}]" for i in (0, 1)]
        candidates += [f"bodies.{b.name}.points.{p}[{i}]" for p in b.points for i in (0, 1)]
    candidates += [f"ground.{g}[{i}]" for g in base.ground for i in (0, 1)]
    candidates += [f"operations.{o.name}.{f}" for o in base.operations
                   for f in ("theta0", "omega0", "t_end")]
    for path in candidates:
        try:
            a, b = get_value(base, path), get_value(fitted, path)
        except ModelError:
            continue
        if a != b:
            out[path] = b
    return out


def model_file_with(study: Any, inputs: Mapping[str, float], header: Sequence[str]) -> str:
    """The model file of ``study`` (its text, ``[set]`` and closing modes) with the
    design ``inputs`` (SI, by model path or pseudo-variable) written in, as TOML text
    headed by the comment lines ``header`` — the one writer of a study's model files
    (the fitted model, the reliability optimum).  Every number the design changes is
    written as a plain SI number (pseudo-variables expanded into the fields they
    scale); comments of the original are not kept; when a changed value belongs to one
    instance of a ``[groups]`` table, the groups are written out in full."""
    import tomllib

    from toggledyn.design.execute import apply_design
    from toggledyn.model.writer import dumps_toml

    base = study.base_mechanism()
    target = apply_design(base, inputs, closing_mode=study.closing_mode,
                          relaxation_mode=study.relaxation_mode,
                          closing_springs=study.closing_springs)
    data = tomllib.loads(study.model_text)
    changes = {p: v for p, v in study.fixed.items() if not p.startswith("@")}
    changes.update(changed_paths(base, target))  # the study's [set] is part of the model
    lines = list(header)
    if "groups" in data and not all(file_spells(data, p) for p in changes):
        from toggledyn.model.groups import expand_groups

        data = expand_groups(data)[0]
        lines.append("The model's [groups] are written out: a changed value belongs to one "
                     "instance.")
    for path, value in changes.items():
        set_in_file_data(data, path, value)
    return dumps_toml(data, "\n".join(lines))
