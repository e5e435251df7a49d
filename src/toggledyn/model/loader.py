"""TOML model files: read a :class:`Mechanism` from a file with units.

Values may be plain numbers (SI: m, kg, s, N, rad) or strings with units
(``"35 mm"``, ``"1.2 kN/m"``, ``"30 deg"``, ``"250 g*mm^2"``).  Every table is checked
for unknown keys, so a misspelt field is an error naming the element, not a silent
default.  The format is documented in ``docs/model-format.md``.
"""

from __future__ import annotations

import stat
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
from toggledyn.model.units import PLAUSIBLE_MAX, shown, to_si

SCHEMA_VERSION = 1

_TOP_KEYS = {"schema_version", "name", "description", "gravity", "ground", "bodies", "joints",
             "springs", "torsion_springs", "loads", "dampers", "rotary_dampers", "operations",
             "hard_stops", "contacts", "breaker", "groups"}


def _keys(table: Mapping[str, Any], allowed: set[str], required: set[str], where: str) -> None:
    if not isinstance(table, Mapping):
        raise ModelError(f"expected a table of {', '.join(sorted(required or allowed))}, got "
                         f"{type(table).__name__} {shown(table)}", where)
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
        raise ModelError(f"expected a list of {n} values such as ['12 mm', '-3 mm'], got "
                         f"{shown(value)}", where)
    return tuple(to_si(v, dim, f"{where}[{k}]") for k, v in enumerate(value))


def _str(value: Any, where: str, example: str = "crank.B", longest: int = 200) -> str:
    if not isinstance(value, str):
        raise ModelError(f"expected a text such as {example!r}, got {type(value).__name__} "
                         f"{shown(value)}", where)
    if len(value) > longest:
        raise ModelError(f"expected a text of at most {longest} characters such as "
                         f"{example!r}, got {shown(value)}", where)
    return value


def _opt_str(value: Any, where: str, example: str) -> str | None:
    return None if value is None else _str(value, where, example)


def _table(data: Mapping[str, Any], key: str, where: str, example: str) -> Mapping[str, Any]:
    """The sub-table ``data[key]`` (empty if absent); anything else is an error."""
    value = data.get(key, {})
    if not isinstance(value, Mapping):
        raise ModelError(f"expected a table of named entries such as {example}, got "
                         f"{type(value).__name__} {shown(value)}", where)
    _names(value, where)
    return value


def _names(table: Mapping[str, Any], where: str) -> None:
    """Names (keys) of a table of elements are short: they are echoed in messages."""
    from toggledyn.model.validation import MAX_NAME

    for k in table:
        if len(k) > MAX_NAME:
            raise ModelError(f"names may have at most {MAX_NAME} characters, got "
                             f"{shown(k)}", where)


def _array(value: Any, where: str, example: str) -> list[Any]:
    """An array (of tables or values); a table or a scalar is an error."""
    if not isinstance(value, list):
        raise ModelError(f"expected an array such as {example}, got {type(value).__name__} "
                         f"{shown(value)}", where)
    return value


def _axis(value: Any, where: str) -> tuple[float, float]:
    """A direction written as two plain numbers (booleans, text, NaN, inf refused)."""
    if (not isinstance(value, list) or len(value) != 2
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)):
        raise ModelError(f"axis must be two plain numbers, e.g. [1, 0], got {shown(value)}",
                         where)
    return (to_si(value[0], "dimensionless", where + "[0]"),
            to_si(value[1], "dimensionless", where + "[1]"))


def load_model(source: str | Path) -> Mechanism:
    """Read a model file (``.toml``) and return the validated :class:`Mechanism`."""
    path = Path(source)
    data = read_toml(path, "model file")
    return model_from_dict(data, default_name=path.stem)


def read_text_file(path: Path, what: str, error: type[ModelError] = ModelError,
                   encoding: str = "utf-8") -> str:
    """The text of ``path`` (UTF-8); a missing, unreadable, non-UTF-8 file or a directory
    is an ``error`` naming the file (and the byte offset of bad UTF-8)."""
    name = _path_text(path)
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        raise error(f"{what} {name} not found") from None
    except (OSError, ValueError) as exc:  # ValueError: a NUL byte in the path
        raise error(f"{what} {name} cannot be read ({getattr(exc, 'strerror', None) or exc})"
                    ) from None
    if stat.S_ISDIR(mode):
        raise error(f"{what} {name} is a directory; give a file")
    if not stat.S_ISREG(mode):  # a pipe or a device would block the read
        raise error(f"{what} {name} is not a regular file; give a file")
    try:
        raw = path.read_bytes()
    except PermissionError:
        raise error(f"{what} {name} cannot be read (permission denied)") from None
    except OSError as exc:
        raise error(f"{what} {name} cannot be read ({exc.strerror or exc})") from None
    try:
        return raw.decode(encoding)
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise error(f"{what} {name} is not valid UTF-8: byte 0x{raw[exc.start]:02x} at byte "
                    f"offset {exc.start} (line {line}); save the file as UTF-8") from None


def _path_text(path: Path) -> str:
    """A file name for a message: control characters escaped, long names cut."""
    text = str(path)
    if not text.isprintable():
        text = repr(text)[1:-1]
    return text if len(text) <= 120 else f"...{text[-100:]}"


def read_toml(path: Path, what: str, error: type[ModelError] = ModelError) -> dict[str, Any]:
    """Parse the TOML file ``path``; every failure is an ``error`` naming the file."""
    text = read_text_file(path, what, error)
    name = _path_text(path)
    try:
        return tomllib.loads(text)
    except RecursionError:
        raise error(f"{what} {name}: nested too deeply to be read") from None
    except ValueError as exc:  # TOMLDecodeError, and int literals beyond the digit limit
        raise error(f"{what} {name}: not valid TOML: {shown(str(exc), 200)[1:-1]}") from None


def model_from_dict(data: Mapping[str, Any], default_name: str = "model") -> Mechanism:
    """Build a :class:`Mechanism` from the parsed contents of a model file; its
    ``[groups.NAME]`` are written out first (:mod:`toggledyn.model.groups`), and an
    error in an element a group made names the group and the instance."""
    from toggledyn.model.groups import expand_groups

    _keys(data, _TOP_KEYS, set(), "model")
    if "groups" not in data:
        return _model_from_dict(data, default_name)
    flat, origin = expand_groups(data)
    try:
        return _model_from_dict(flat, default_name)
    except ModelError as exc:
        el = exc.element or ""
        src = next((w for k, w in origin.items() if el == k or el.startswith(k + ".")), None)
        if src is None:
            raise
        text = str(exc)
        text = text[len(el) + 2:] if text.startswith(el + ": ") else text
        raise type(exc)(text, f"{el} (from {src})") from None


def _model_from_dict(data: Mapping[str, Any], default_name: str) -> Mechanism:
    _keys(data, _TOP_KEYS - {"groups"}, {"bodies", "joints"}, "model")
    ver = data.get("schema_version", SCHEMA_VERSION)
    if isinstance(ver, bool) or ver != SCHEMA_VERSION:
        raise ModelError(f"schema_version {shown(ver)} is not supported; this toggledyn reads "
                         f"version {SCHEMA_VERSION}", "model.schema_version")
    name = _str(data.get("name", default_name), "model.name", "my-mechanism")
    description = _str(data.get("description", ""), "model.description", "a toggle clamp",
                       longest=10_000)
    gravity = _vec(data["gravity"], "acceleration", "gravity") if "gravity" in data else (0.0, 0.0)
    ground = {k: _vec(v, "length", f"ground.{k}")
              for k, v in _table(data, "ground", "ground", "[ground] A = ['0 mm', '0 mm']").items()}

    bodies = []
    for bname, b in _table(data, "bodies", "bodies", "[bodies.crank]").items():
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
        _names(pts, w + ".points")
        bodies.append(Body(
            name=bname, mass=to_si(b["mass"], "mass", w + ".mass"),
            inertia=to_si(b["inertia"], "inertia", w + ".inertia"),
            cg=_vec(b["cg"], "length", w + ".cg") if "cg" in b else (0.0, 0.0),  # type: ignore[arg-type]
            points={k: _vec(v, "length", f"{w}.points.{k}") for k, v in pts.items()},  # type: ignore[misc]
            pose=pose))

    joints: list[Joint] = []
    for jname, j in _table(data, "joints", "joints", "[joints.A]").items():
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
            axis = _axis(j.get("axis", [1.0, 0.0]), w + ".axis")
            joints.append(Prismatic(
                jname, _str(j["guide"], w + ".guide"), _str(j["slider"], w + ".slider"),
                axis=axis,
                length=to_si(j.get("length", 0.0), "length", w + ".length"),
                viscous=to_si(j.get("viscous", 0.0), "damping", w + ".viscous"),
                mu=to_si(j.get("mu", 0.0), "dimensionless", w + ".mu"),
                mu_static=to_si(j["mu_static"], "dimensionless", w + ".mu_static")
                if "mu_static" in j else None))
        else:
            raise ModelError(f"type must be 'revolute' or 'prismatic', got {shown(kind)}",
                             w + ".type")

    forces: list[ForceElement] = []
    for sname, s in _table(data, "springs", "springs", "[springs.drive]").items():
        w = f"springs.{sname}"
        _keys(s, {"a", "b", "stiffness", "free_length", "preload", "mode", "gap", "table",
                  "role"}, {"a", "b"}, w)
        table = None
        if "table" in s:
            rows = _array(s["table"], w + ".table", "[['0 mm', '0 N'], ['5 mm', '40 N']]")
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
            mode=_str(s.get("mode", "both"), w + ".mode", "compression"),  # type: ignore[arg-type]
            gap=to_si(s.get("gap", 0.0), "length", w + ".gap"),
            table=table, role=_str(s.get("role", ""), w + ".role", "closing")))
    for tname, s in _table(data, "torsion_springs", "torsion_springs",
                           "[torsion_springs.return]").items():
        w = f"torsion_springs.{tname}"
        _keys(s, {"joint", "stiffness", "free_angle", "preload"}, {"joint", "stiffness"}, w)
        forces.append(TorsionSpring(
            tname, _str(s["joint"], w + ".joint"),
            stiffness=to_si(s["stiffness"], "rotational_stiffness", w + ".stiffness"),
            free_angle=to_si(s["free_angle"], "angle", w + ".free_angle")
            if "free_angle" in s else None,
            preload=to_si(s["preload"], "torque", w + ".preload") if "preload" in s else None))
    for lname, s in _table(data, "loads", "loads", "[loads.press]").items():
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
                                 reaction=_opt_str(s.get("reaction"), w + ".reaction",
                                                   "ground")))
        else:
            raise ModelError(f"type must be 'force' or 'torque', got {shown(kind)}", w + ".type")
    for dname, s in _table(data, "dampers", "dampers", "[dampers.dashpot]").items():
        w = f"dampers.{dname}"
        _keys(s, {"a", "b", "damping"}, {"a", "b", "damping"}, w)
        forces.append(Damper(dname, _str(s["a"], w + ".a"), _str(s["b"], w + ".b"),
                             to_si(s["damping"], "damping", w + ".damping")))
    for dname, s in _table(data, "rotary_dampers", "rotary_dampers",
                           "[rotary_dampers.pivot]").items():
        w = f"rotary_dampers.{dname}"
        _keys(s, {"joint", "damping"}, {"joint", "damping"}, w)
        forces.append(RotaryDamper(dname, _str(s["joint"], w + ".joint"),
                                   to_si(s["damping"], "rotational_damping", w + ".damping")))

    joint_kinds = {j.name: j for j in joints}
    hard_stops = []
    for hname, h in _table(data, "hard_stops", "hard_stops", "[hard_stops.toggle]").items():
        w = f"hard_stops.{hname}"
        _keys(h, {"output", "min", "max", "restitution", "rest_speed", "wave_speed", "radius",
                  "latch"}, {"output"}, w)
        out = _str(h["output"], w + ".output")
        dim = _channel(out, "angle", "angular_velocity", forces, joint_kinds, w + ".output")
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
    for cname, c in _table(data, "contacts", "contacts", "[contacts.pole1]").items():
        w = f"contacts.{cname}"
        _keys(c, {"a", "b", "stiffness", "exponent", "restitution", "law", "axis", "clearance",
                  "rest_speed"}, {"a", "b", "stiffness"}, w)
        n = to_si(c.get("exponent", 1.5), "dimensionless", w + ".exponent")
        if not 1.0 <= n <= 3.0:
            raise ModelError(f"exponent must be in [1, 3] (1.5 for Hertz), got {n!r}",
                             w + ".exponent")
        contacts.append(Contact(
            cname, _str(c["a"], w + ".a"), _str(c["b"], w + ".b"),
            stiffness=_contact_stiffness(c["stiffness"], n, w + ".stiffness"), exponent=n,
            restitution=to_si(c.get("restitution", 0.5), "dimensionless", w + ".restitution"),
            law=_str(c.get("law", "flores"), w + ".law", "flores"),  # type: ignore[arg-type]
            axis=_axis(c["axis"], w + ".axis") if "axis" in c else None,
            clearance=to_si(c.get("clearance", 0.0), "length", w + ".clearance"),
            rest_speed=to_si(c.get("rest_speed", 0.1), "velocity", w + ".rest_speed")))
    operations = []
    for k, o in enumerate(_array(data.get("operations", []), "operations",
                                 "[[operations]] tables")):
        w = f"operations[{k}]"
        if isinstance(o, Mapping) and isinstance(o.get("name"), str):
            w = f"operations.{shown(o['name'])[1:-1]}"
        _keys(o, {"name", "coordinate", "theta0", "omega0", "t_end", "offset", "locked", "stops",
                  "description", "output", "assemblies", "start", "rtol", "atol", "max_step",
                  "t_out", "free_coordinates"},
              {"name", "coordinate", "theta0"}, w)
        w = f"operations.{_str(o['name'], w + '.name', 'close')}"
        coord = _str(o["coordinate"], w + ".coordinate")
        if coord not in joint_kinds:
            raise ModelError(f"coordinate must name a joint, got {coord!r}; joints are: "
                             f"{', '.join(joint_kinds)}", w + ".coordinate")
        lin = isinstance(joint_kinds[coord], Prismatic)
        cdim, vdim = ("length", "velocity") if lin else ("angle", "angular_velocity")
        stops = []
        for i, st in enumerate(_array(o.get("stops", []), w + ".stops",
                                      "[[operations.stops]] tables")):
            ws = f"{w}.stops[{i}]"
            _keys(st, {"output", "value", "direction", "terminal", "name"}, {"output", "value"}, ws)
            out = _str(st["output"], ws + ".output")
            stops.append(StopCondition(
                out, to_si(st["value"], _channel(out, cdim, vdim, forces, joint_kinds,
                                                 f"operation {o['name']}: {ws}.output"),
                           ws + ".value"),
                direction=_direction(st.get("direction", 0), ws + ".direction"),
                terminal=_bool(st.get("terminal", True), ws + ".terminal"),
                name=_opt_str(st.get("name"), ws + ".name", "handle at -20 deg")))
        assemblies = _coordinate_starts(o, "assemblies", w, joint_kinds)
        free = _coordinate_starts(o, "free_coordinates", w, joint_kinds)
        integ = _integration(o, w)
        t_end = (integ["t_out"][-1] if "t_out" in integ and "t_end" not in o
                 else to_si(o.get("t_end", 0.1), "time", w + ".t_end"))
        operations.append(Operation(
            name=o["name"], coordinate=coord,
            theta0=to_si(o["theta0"], cdim, w + ".theta0"),
            omega0=to_si(o.get("omega0", 0.0), vdim, w + ".omega0"),
            t_end=t_end,
            offset=to_si(o.get("offset", 0.0), cdim, w + ".offset"),
            locked=tuple(_str(b, f"{w}.locked[{i}]", "latch")
                         for i, b in enumerate(_array(o.get("locked", []), w + ".locked",
                                                      "['latch']"))),
            stops=tuple(stops),
            description=_str(o.get("description", ""), w + ".description", "close the clamp",
                             longest=10_000),
            output=_str(o["output"], w + ".output") if "output" in o else None,
            assemblies=tuple(assemblies),
            free_coordinates=tuple(free),
            start=_str(o.get("start", "previous"), w + ".start", "previous"),  # type: ignore[arg-type]
            **integ))
    breaker = _breaker(data["breaker"]) if "breaker" in data else None

    return Mechanism(name=name, bodies=tuple(bodies), joints=tuple(joints), ground=ground,
                     forces=tuple(forces), operations=tuple(operations), gravity=gravity,  # type: ignore[arg-type]
                     hard_stops=tuple(hard_stops), contacts=tuple(contacts), breaker=breaker,
                     description=description)


def _coordinate_starts(o: Mapping[str, Any], key: str, w: str,
                       joint_kinds: Mapping[str, Any]) -> list[AssemblyStart]:
    """The ``[[operations.assemblies]]`` (``key`` "assemblies": a further assembly's
    coordinate joint, any kind, its start ``theta0`` or ``"equilibrium"``, the default)
    or ``[[operations.free_coordinates]]`` (``key`` "free_coordinates": a further
    coordinate of the main assembly, a revolute joint, its start or None) of operation
    table ``o`` (``w``: where it is, for messages), in SI units."""
    further = key == "free_coordinates"
    out = []
    for i, a in enumerate(_array(o.get(key, []), f"{w}.{key}", f"[[operations.{key}]] tables")):
        wa = f"{w}.{key}[{i}]"
        _keys(a, {"coordinate", "theta0", "omega0", "offset"}, {"coordinate"}, wa)
        ac = _str(a["coordinate"], wa + ".coordinate")
        if further and not isinstance(joint_kinds.get(ac), Revolute):
            raise ModelError(f"a further coordinate must name a revolute joint, got {ac!r}",
                             wa + ".coordinate")
        if ac not in joint_kinds:
            raise ModelError(f"coordinate must name a joint, got {ac!r}", wa + ".coordinate")
        lin = isinstance(joint_kinds[ac], Prismatic)
        adim, avdim = ("length", "velocity") if lin else ("angle", "angular_velocity")
        # the start value, or (an assembly) the word "equilibrium", or (a further
        # coordinate) nothing: None, the drawn or given configuration's
        t0 = a.get("theta0", None if further else "equilibrium")
        out.append(AssemblyStart(
            ac, None if t0 is None or (not further and t0 == "equilibrium")
            else to_si(t0, adim, wa + ".theta0"),
            omega0=to_si(a.get("omega0", 0.0), avdim, wa + ".omega0"),
            offset=to_si(a.get("offset", 0.0), adim, wa + ".offset")))
    return out


def _bool(value: Any, where: str) -> bool:
    if not isinstance(value, bool):
        raise ModelError(f"expected true or false (TOML booleans, unquoted), got "
                         f"{type(value).__name__} {shown(value)}", where)
    return value


def _direction(value: Any, where: str) -> int:
    """A stop direction: the integer -1, 0 or +1 (no truncation of 0.5, no booleans)."""
    if isinstance(value, bool) or not isinstance(value, int | float) or value not in (-1, 0, 1):
        raise ModelError(f"direction must be -1 (falling), 0 (both) or 1 (rising), got "
                         f"{shown(value)}", where)
    return int(value)


def _contact_stiffness(value: Any, n: float, where: str) -> float:
    """Contact stiffness in N/m^n: a number (SI) or a string with units of N/m^n."""
    largest = PLAUSIBLE_MAX["stiffness"] * 1e3
    if isinstance(value, str):
        from toggledyn.model.units import check_range, parse_quantity, registry

        expected = f"a stiffness in N/m^{n:g} such as '2e9 N/m**{n:g}'"
        magnitude, units = parse_quantity(value, expected, where)
        if units is None:
            return check_range(magnitude, "dimensionless", where, value, largest)
        try:
            si = float(registry().Quantity(magnitude, units).to(f"N / m ** {n}").magnitude)
        except Exception:
            raise ModelError(f"cannot read {shown(value)} as {expected}", where) from None
        return check_range(si, "dimensionless", where, value, largest)
    return to_si(value, "dimensionless", where, largest=largest)


def _breaker(b: Any) -> Breaker:
    w = "breaker"
    if not isinstance(b, Mapping):
        raise ModelError(f"breaker must be a table, got {type(b).__name__} {shown(b)}", w)
    _keys(b, {"poles", "closing", "opening", "closing_window", "opening_window", "tolerances",
              "recharge_time"}, {"poles"}, w)
    poles = []
    for pname, p in _table(b, "poles", w + ".poles", "[breaker.poles.pole1]").items():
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
    return Breaker(tuple(poles), closing=_opt_str(b.get("closing"), w + ".closing", "close"),
                   opening=_opt_str(b.get("opening"), w + ".opening", "open"),
                   closing_window=window("closing_window"),
                   opening_window=window("opening_window"), tolerances=tolerances,
                   recharge_time=to_si(b["recharge_time"], "time", w + ".recharge_time")
                   if "recharge_time" in b else None)


def _bad_row(where: str, k: int) -> tuple[float, float]:
    raise ModelError("each table row must be [deflection, force]", f"{where}.table[{k}]")


def _channel(out: str, cdim: str, vdim: str, forces: list[ForceElement],
             joints: Mapping[str, Joint], where: str) -> str:
    """The dimension of channel ``out``; an unknown channel is an error at ``where``."""
    try:
        dim = _channel_dimension(out, cdim, vdim, forces, joints)
    except ModelError as exc:
        raise ModelError(str(exc), where) from None
    if dim == "dimensionless":  # a malformed channel: no value can be read against it
        raise ModelError(f"unknown output {shown(out)}; channels are theta, omega, "
                         "body.NAME.angle|x|y, point.BODY.POINT.x|y, spring.NAME.length|force, "
                         "joint.NAME.coordinate", where)
    return dim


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
    if parts[0] in ("theta", "omega", "body", "point", "spring", "joint"):
        return "dimensionless"  # a malformed channel of a known kind: the check names it
    raise ModelError(f"unknown output {shown(out)}; channels are theta, omega, "
                     "body.NAME.angle|x|y, point.BODY.POINT.x|y, spring.NAME.length|force, "
                     "joint.NAME.coordinate")


def _integration(o: Mapping[str, Any], w: str) -> dict[str, Any]:
    """The adaptive integrator's settings of an ``[[operations]]`` table (``rtol``,
    ``atol``, ``max_step`` in s, ``t_out`` output times), checked
    (:mod:`toggledyn.model.integration`)."""
    from toggledyn.model.integration import check_t_out, check_tolerances, parse_times

    out: dict[str, Any] = {}
    for k in ("rtol", "atol"):
        if k in o:
            out[k] = to_si(o[k], "dimensionless", f"{w}.{k}")
    if "max_step" in o:
        out["max_step"] = to_si(o["max_step"], "time", w + ".max_step")
    check_tolerances(out.get("rtol"), out.get("atol"), out.get("max_step"), w)
    if "t_out" in o:
        out["t_out"] = parse_times(o["t_out"], w + ".t_out")
        t_end = to_si(o.get("t_end", 0.1), "time", w + ".t_end") if "t_end" in o else None
        check_t_out(out["t_out"], w + ".t_out", t_end)
    return out
