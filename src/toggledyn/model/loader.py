"""TOML model files: read a :class:`Mechanism` from a file with units.

Values may be plain numbers (SI: m, kg, s, N, rad) or strings with units
(``"35 mm"``, ``"1.2 kN/m"``, ``"30 deg"``, ``"250 g*mm^2"``).  Every table is checked
for unknown keys, so a misspelt field is an error naming the element, not a silent
default.  The format is documented in ``docs/model-format.md``.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from toggledyn.errors import ModelError
from toggledyn.model.elements import (
    AssemblyStart,
    Body,
    Breaker,
    Contact,
    Damper,
    Force,
    ForceElement,
    HardStop,
    Joint,
    Mechanism,
    Operation,
    Pole,
    Prismatic,
    Revolute,
    RotaryDamper,
    Spring,
    StopCondition,
    Torque,
    TorsionSpring,
)
from toggledyn.model.units import to_si

SCHEMA_VERSION = 1

_TOP_KEYS = {"schema_version", "name", "description", "gravity", "ground", "bodies", "joints",
             "springs", "torsion_springs", "loads", "dampers", "rotary_dampers", "operations",
             "hard_stops", "contacts", "breaker"}


def _keys(table: Mapping[str, Any], allowed: set[str], required: set[str], where: str) -> None:
    if not isinstance(table, Mapping):
        raise ModelError(f"expected a table, got {type(table).__name__}", where)
    unknown = set(table) - allowed
    if unknown:
        raise ModelError(
            f"unknown key(s) {', '.join(sorted(unknown))}; allowed: {', '.join(sorted(allowed))}",
            where)
    missing = required - set(table)
    if missing:
        raise ModelError(f"missing required key(s) {', '.join(sorted(missing))}", where)


def _vec(value: Any, dim: str, where: str, n: int = 2) -> tuple[float, ...]:
    if not isinstance(value, list | tuple) or len(value) != n:
        raise ModelError(f"expected a list of {n} values such as ['12 mm', '-3 mm'], got {value!r}",
                         where)
    return tuple(to_si(v, dim, f"{where}[{k}]") for k, v in enumerate(value))


def _str(value: Any, where: str) -> str:
    if not isinstance(value, str):
        raise ModelError(f"expected a text such as 'crank.B', got {value!r}", where)
    return value


def load_model(source: str | Path) -> Mechanism:
    """Read a model file (``.toml``) and return the validated :class:`Mechanism`."""
    path = Path(source)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ModelError(f"model file {str(path)!r} not found") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(f"{path}: not valid TOML: {exc}") from None
    return model_from_dict(data, default_name=path.stem)


def model_from_dict(data: Mapping[str, Any], default_name: str = "model") -> Mechanism:
    """Build a :class:`Mechanism` from the parsed contents of a model file."""
    _keys(data, _TOP_KEYS, {"bodies", "joints"}, "model")
    ver = data.get("schema_version", SCHEMA_VERSION)
    if ver != SCHEMA_VERSION:
        raise ModelError(f"schema_version {ver!r} is not supported; this toggledyn reads "
                         f"version {SCHEMA_VERSION}", "model")
    name = str(data.get("name", default_name))
    gravity = _vec(data["gravity"], "acceleration", "gravity") if "gravity" in data else (0.0, 0.0)
    ground = {k: _vec(v, "length", f"ground.{k}") for k, v in data.get("ground", {}).items()}

    bodies = []
    for bname, b in data["bodies"].items():
        w = f"bodies.{bname}"
        _keys(b, {"mass", "inertia", "cg", "points", "pose"}, {"mass", "inertia"}, w)
        pose = (0.0, 0.0, 0.0)
        if "pose" in b:
            p = b["pose"]
            if not isinstance(p, list) or len(p) != 3:
                raise ModelError("pose must be [x, y, angle], e.g. ['10 mm', '0 mm', '30 deg']",
                                 w + ".pose")
            pose = (to_si(p[0], "length", w + ".pose[0]"), to_si(p[1], "length", w + ".pose[1]"),
                    to_si(p[2], "angle", w + ".pose[2]"))
        pts = b.get("points", {})
        if not isinstance(pts, Mapping):
            raise ModelError("points must be a table of name = [x, y]", w + ".points")
        bodies.append(Body(
            name=bname, mass=to_si(b["mass"], "mass", w + ".mass"),
            inertia=to_si(b["inertia"], "inertia", w + ".inertia"),
            cg=_vec(b["cg"], "length", w + ".cg") if "cg" in b else (0.0, 0.0),  # type: ignore[arg-type]
            points={k: _vec(v, "length", f"{w}.points.{k}") for k, v in pts.items()},  # type: ignore[misc]
            pose=pose))

    joints: list[Joint] = []
    for jname, j in data["joints"].items():
        w = f"joints.{jname}"
        kind = j.get("type", "revolute") if isinstance(j, Mapping) else None
        friction = {"mu", "mu_static", "viscous"}
        if kind == "revolute":
            _keys(j, {"type", "a", "b", "pin_radius"} | friction, {"a", "b"}, w)
            joints.append(Revolute(
                jname, _str(j["a"], w + ".a"), _str(j["b"], w + ".b"),
                pin_radius=to_si(j.get("pin_radius", 0.0), "length", w + ".pin_radius"),
                viscous=to_si(j.get("viscous", 0.0), "rotational_damping", w + ".viscous"),
                mu=to_si(j.get("mu", 0.0), "dimensionless", w + ".mu"),
                mu_static=to_si(j["mu_static"], "dimensionless", w + ".mu_static")
                if "mu_static" in j else None))
        elif kind == "prismatic":
            _keys(j, {"type", "guide", "slider", "axis", "length"} | friction,
                  {"guide", "slider"}, w)
            axis = j.get("axis", [1.0, 0.0])
            if not isinstance(axis, list) or len(axis) != 2 or not all(
                    isinstance(v, int | float) for v in axis):
                raise ModelError("axis must be two plain numbers, e.g. [1, 0]", w + ".axis")
            joints.append(Prismatic(
                jname, _str(j["guide"], w + ".guide"), _str(j["slider"], w + ".slider"),
                axis=(float(axis[0]), float(axis[1])),
                length=to_si(j.get("length", 0.0), "length", w + ".length"),
                viscous=to_si(j.get("viscous", 0.0), "damping", w + ".viscous"),
                mu=to_si(j.get("mu", 0.0), "dimensionless", w + ".mu"),
                mu_static=to_si(j["mu_static"], "dimensionless", w + ".mu_static")
                if "mu_static" in j else None))
        else:
            raise ModelError(f"type must be 'revolute' or 'prismatic', got {kind!r}", w)

    forces: list[ForceElement] = []
    for sname, s in data.get("springs", {}).items():
        w = f"springs.{sname}"
        _keys(s, {"a", "b", "stiffness", "free_length", "preload", "mode", "gap", "table",
                  "role"}, {"a", "b"}, w)
        table = None
        if "table" in s:
            rows = s["table"]
            if not isinstance(rows, list):
                raise ModelError("table must be a list of [deflection, force] rows", w + ".table")
            table = tuple((to_si(r[0], "length", f"{w}.table[{k}][0]"),
                           to_si(r[1], "force", f"{w}.table[{k}][1]"))
                          if isinstance(r, list) and len(r) == 2 else _bad_row(w, k)
                          for k, r in enumerate(rows))
        forces.append(Spring(
            sname, _str(s["a"], w + ".a"), _str(s["b"], w + ".b"),
            stiffness=to_si(s.get("stiffness", 0.0), "stiffness", w + ".stiffness"),
            free_length=to_si(s["free_length"], "length", w + ".free_length")
            if "free_length" in s else None,
            preload=to_si(s["preload"], "force", w + ".preload") if "preload" in s else None,
            mode=s.get("mode", "both"), gap=to_si(s.get("gap", 0.0), "length", w + ".gap"),
            table=table, role=str(s.get("role", ""))))
    for tname, s in data.get("torsion_springs", {}).items():
        w = f"torsion_springs.{tname}"
        _keys(s, {"joint", "stiffness", "free_angle", "preload"}, {"joint", "stiffness"}, w)
        forces.append(TorsionSpring(
            tname, _str(s["joint"], w + ".joint"),
            stiffness=to_si(s["stiffness"], "rotational_stiffness", w + ".stiffness"),
            free_angle=to_si(s["free_angle"], "angle", w + ".free_angle")
            if "free_angle" in s else None,
            preload=to_si(s["preload"], "torque", w + ".preload") if "preload" in s else None))
    for lname, s in data.get("loads", {}).items():
        w = f"loads.{lname}"
        kind = s.get("type") if isinstance(s, Mapping) else None
        if kind == "force":
            _keys(s, {"type", "point", "fx", "fy"}, {"type", "point"}, w)
            forces.append(Force(lname, _str(s["point"], w + ".point"),
                                fx=to_si(s.get("fx", 0.0), "force", w + ".fx"),
                                fy=to_si(s.get("fy", 0.0), "force", w + ".fy")))
        elif kind == "torque":
            _keys(s, {"type", "body", "torque", "reaction"}, {"type", "body", "torque"}, w)
            forces.append(Torque(lname, _str(s["body"], w + ".body"),
                                 to_si(s["torque"], "torque", w + ".torque"),
                                 reaction=s.get("reaction")))
        else:
            raise ModelError(f"type must be 'force' or 'torque', got {kind!r}", w)
    for dname, s in data.get("dampers", {}).items():
        w = f"dampers.{dname}"
        _keys(s, {"a", "b", "damping"}, {"a", "b", "damping"}, w)
        forces.append(Damper(dname, _str(s["a"], w + ".a"), _str(s["b"], w + ".b"),
                             to_si(s["damping"], "damping", w + ".damping")))
    for dname, s in data.get("rotary_dampers", {}).items():
        w = f"rotary_dampers.{dname}"
        _keys(s, {"joint", "damping"}, {"joint", "damping"}, w)
        forces.append(RotaryDamper(dname, _str(s["joint"], w + ".joint"),
                                   to_si(s["damping"], "rotational_damping", w + ".damping")))

    joint_kinds = {j.name: j for j in joints}
    hard_stops = []
    for hname, h in data.get("hard_stops", {}).items():
        w = f"hard_stops.{hname}"
        _keys(h, {"output", "min", "max", "restitution", "rest_speed", "wave_speed", "radius",
                  "latch"}, {"output"}, w)
        out = _str(h["output"], w + ".output")
        dim = _channel_dimension(out, "angle", "angular_velocity", forces, joint_kinds)
        coord_dim = dim
        if out == "theta":
            raise ModelError("a hard stop on 'theta' depends on the operation; name the "
                             "joint instead: output = 'joint.NAME.coordinate'", w + ".output")
        hard_stops.append(HardStop(
            hname, out,
            min=to_si(h["min"], coord_dim, w + ".min") if "min" in h else None,
            max=to_si(h["max"], coord_dim, w + ".max") if "max" in h else None,
            restitution=to_si(h.get("restitution", 0.0), "dimensionless", w + ".restitution"),
            rest_speed=to_si(h["rest_speed"], "velocity" if dim == "length" else
                             "angular_velocity", w + ".rest_speed") if "rest_speed" in h
            else 1e-4,
            wave_speed=to_si(h["wave_speed"], "velocity", w + ".wave_speed")
            if "wave_speed" in h else None,
            radius=to_si(h["radius"], "length", w + ".radius") if "radius" in h else None,
            latch=_bool(h.get("latch", False), w + ".latch")))
    contacts = []
    for cname, c in data.get("contacts", {}).items():
        w = f"contacts.{cname}"
        _keys(c, {"a", "b", "stiffness", "exponent", "restitution", "law", "axis", "clearance",
                  "rest_speed"}, {"a", "b", "stiffness"}, w)
        n = float(c.get("exponent", 1.5))
        contacts.append(Contact(
            cname, _str(c["a"], w + ".a"), _str(c["b"], w + ".b"),
            stiffness=_contact_stiffness(c["stiffness"], n, w + ".stiffness"), exponent=n,
            restitution=to_si(c.get("restitution", 0.5), "dimensionless", w + ".restitution"),
            law=c.get("law", "flores"),
            axis=tuple(float(v) for v in _vec(c["axis"], "dimensionless", w + ".axis"))  # type: ignore[arg-type]
            if "axis" in c else None,
            clearance=to_si(c.get("clearance", 0.0), "length", w + ".clearance"),
            rest_speed=to_si(c.get("rest_speed", 0.1), "velocity", w + ".rest_speed")))
    operations = []
    for k, o in enumerate(data.get("operations", [])):
        w = f"operations[{k}]"
        _keys(o, {"name", "coordinate", "theta0", "omega0", "t_end", "offset", "locked", "stops",
                  "description", "output", "assemblies", "start"},
              {"name", "coordinate", "theta0"}, w)
        w = f"operations.{o['name']}"
        coord = _str(o["coordinate"], w + ".coordinate")
        if coord not in joint_kinds:
            raise ModelError(f"coordinate must name a joint, got {coord!r}; joints are: "
                             f"{', '.join(joint_kinds)}", w + ".coordinate")
        lin = isinstance(joint_kinds[coord], Prismatic)
        cdim, vdim = ("length", "velocity") if lin else ("angle", "angular_velocity")
        stops = []
        for i, st in enumerate(o.get("stops", [])):
            ws = f"{w}.stops[{i}]"
            _keys(st, {"output", "value", "direction", "terminal", "name"}, {"output", "value"}, ws)
            out = _str(st["output"], ws + ".output")
            stops.append(StopCondition(
                out, to_si(st["value"], _channel_dimension(out, cdim, vdim, forces, joint_kinds),
                           ws + ".value"),
                direction=int(st.get("direction", 0)), terminal=bool(st.get("terminal", True)),
                name=st.get("name")))
        assemblies = []
        for i, a in enumerate(o.get("assemblies", [])):
            wa = f"{w}.assemblies[{i}]"
            _keys(a, {"coordinate", "theta0", "omega0", "offset"}, {"coordinate"}, wa)
            ac = _str(a["coordinate"], wa + ".coordinate")
            if ac not in joint_kinds:
                raise ModelError(f"coordinate must name a joint, got {ac!r}", wa + ".coordinate")
            alin = isinstance(joint_kinds[ac], Prismatic)
            adim, avdim = ("length", "velocity") if alin else ("angle", "angular_velocity")
            t0 = a.get("theta0", "equilibrium")
            assemblies.append(AssemblyStart(
                ac, None if t0 == "equilibrium" else to_si(t0, adim, wa + ".theta0"),
                omega0=to_si(a.get("omega0", 0.0), avdim, wa + ".omega0"),
                offset=to_si(a.get("offset", 0.0), adim, wa + ".offset")))
        operations.append(Operation(
            name=str(o["name"]), coordinate=coord,
            theta0=to_si(o["theta0"], cdim, w + ".theta0"),
            omega0=to_si(o.get("omega0", 0.0), vdim, w + ".omega0"),
            t_end=to_si(o.get("t_end", 0.1), "time", w + ".t_end"),
            offset=to_si(o.get("offset", 0.0), cdim, w + ".offset"),
            locked=tuple(o.get("locked", ())), stops=tuple(stops),
            description=str(o.get("description", "")),
            output=_str(o["output"], w + ".output") if "output" in o else None,
            assemblies=tuple(assemblies), start=o.get("start", "previous")))
    breaker = _breaker(data["breaker"]) if "breaker" in data else None

    return Mechanism(name=name, bodies=tuple(bodies), joints=tuple(joints), ground=ground,
                     forces=tuple(forces), operations=tuple(operations), gravity=gravity,  # type: ignore[arg-type]
                     hard_stops=tuple(hard_stops), contacts=tuple(contacts), breaker=breaker,
                     description=str(data.get("description", "")))


def _bool(value: Any, where: str) -> bool:
    if not isinstance(value, bool):
        raise ModelError(f"expected true or false, got {value!r}", where)
    return value


def _contact_stiffness(value: Any, n: float, where: str) -> float:
    """Contact stiffness in N/m^n: a number (SI) or a string with units of N/m^n."""
    if isinstance(value, str):
        from toggledyn.model.units import registry

        try:
            q = registry().Quantity(value)
            return float(q.to(f"N / m ** {n}").magnitude)
        except Exception as exc:
            raise ModelError(f"cannot read {value!r} as a stiffness in N/m^{n:g}: {exc}",
                             where) from None
    return to_si(value, "dimensionless", where)


def _breaker(b: Any) -> Breaker:
    w = "breaker"
    if not isinstance(b, Mapping):
        raise ModelError("breaker must be a table", w)
    _keys(b, {"poles", "closing", "opening", "closing_window", "opening_window", "tolerances"},
          {"poles"}, w)
    poles = []
    for pname, p in b["poles"].items():
        wp = f"{w}.poles.{pname}"
        _keys(p, {"travel", "touch"}, {"travel", "touch"}, wp)
        poles.append(Pole(pname, _str(p["travel"], wp + ".travel"),
                          _str(p["touch"], wp + ".touch")))

    def window(key: str) -> tuple[float, float] | None:
        if key not in b:
            return None
        v = _vec(b[key], "length", f"{w}.{key}")
        return (v[0], v[1])
    tolerances = None
    if "tolerances" in b:  # the analyser's windows (toggledyn.breaker.analyser)
        from toggledyn.model.tolerances import parse_tolerances

        tolerances = parse_tolerances(b["tolerances"], f"{w}.tolerances",
                                      name="the model's [breaker.tolerances]")
    return Breaker(tuple(poles), closing=b.get("closing"), opening=b.get("opening"),
                   closing_window=window("closing_window"),
                   opening_window=window("opening_window"), tolerances=tolerances)


def _bad_row(where: str, k: int) -> tuple[float, float]:
    raise ModelError("each table row must be [deflection, force]", f"{where}.table[{k}]")


def _channel_dimension(out: str, cdim: str, vdim: str, forces: list[ForceElement],
                       joints: Mapping[str, Joint]) -> str:
    parts = out.split(".")
    if parts == ["theta"]:
        return cdim
    if parts == ["omega"]:
        return vdim
    if parts[0] == "body":
        return "angle" if parts[-1] == "angle" else "length"
    if parts[0] == "point":
        return "length"
    if parts[0] == "spring" and len(parts) == 3:
        rot = any(f.name == parts[1] and isinstance(f, TorsionSpring | RotaryDamper)
                  for f in forces)
        if parts[2] == "length":
            return "angle" if rot else "length"
        return "torque" if rot else "force"
    if parts[0] == "joint" and len(parts) == 3 and parts[1] in joints:
        return "length" if isinstance(joints[parts[1]], Prismatic) else "angle"
    return "dimensionless"  # an unknown channel: the mechanism check names it
