"""Checks that a :class:`~toggledyn.model.elements.Mechanism` is well formed.

These are the checks that need no assembly: names, references, signs of masses and
stiffnesses, finiteness.  Mobility and assembly are checked when the mechanism is
compiled for an operation (:mod:`toggledyn.kinematics.system`).
"""

from __future__ import annotations

import contextvars
import itertools
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from toggledyn.errors import ModelError
from toggledyn.model.units import shown

#: set while checking a variant whose point references are those of an already checked
#: model (a design of a study: only values change), so they are not looked up again
TRUSTED_REFERENCES: contextvars.ContextVar[bool] = contextvars.ContextVar(
    "trusted_references", default=False)

#: set while checking a variant of an already checked model (a study's design): the
#: elements the variant shares with it (the same immutable objects) are not checked
#: again when :func:`_shares_checks_with` finds the variant built like it (the same
#: bodies, equal ground points, the same element kinds and names in order); every element
#: that differs is checked in full
CHECKED_BASE: contextvars.ContextVar[Mechanism | None] = contextvars.ContextVar(
    "checked_base", default=None)

if TYPE_CHECKING:
    from toggledyn.model.elements import Mechanism


def _finite(value: float, where: str) -> None:
    if not math.isfinite(value):
        raise ModelError(f"value {shown(value)} is not finite", where)


def split_ref(ref: str, where: str) -> tuple[str, str]:
    """Split ``"body.point"`` into its parts, with a clear error for other text."""
    if not isinstance(ref, str) or ref.count(".") != 1 or ref.startswith(".") or ref.endswith("."):
        raise ModelError(
            f"point reference {shown(ref)} must be written 'body.point' (or 'ground.point')", where
        )
    body, point = ref.split(".")
    return body, point


def check_point(mech: Mechanism, ref: str, where: str) -> None:
    """Raise :class:`ModelError` unless ``ref`` names an existing point."""
    if TRUSTED_REFERENCES.get():
        return
    from toggledyn.model.elements import GROUND

    body, point = split_ref(ref, where)
    if body == GROUND:
        if point not in mech.ground:
            known = ", ".join(sorted(mech.ground)) or "none"
            raise ModelError(
                f"unknown ground point {shown(point)} in {shown(ref)}; ground points are: "
                f"{known}", where
            )
        return
    names = {b.name: b for b in mech.bodies}
    if body not in names:
        known = ", ".join(sorted(names)) or "none"
        raise ModelError(f"unknown body {shown(body)} in {shown(ref)}; bodies are: {known}", where)
    if point != "cg" and point not in names[body].points:
        known = ", ".join(sorted(names[body].points)) or "none"
        raise ModelError(
            f"body {shown(body)} has no point {shown(point)}; its points are: {known} "
            "(and 'cg')", where
        )


#: The longest name of a body, joint or force element.
MAX_NAME = 100

#: The range of friction coefficients (mu, mu_static) a joint may have.
MU_RANGE = (0.0, 1.5)

#: Two pivots closer than this (m) are taken as one place.
COINCIDENT = 1e-9


def _point_xy(mech: Mechanism, ref: str) -> tuple[str, tuple[float, float]]:
    """(body, local coordinates m) of an existing point reference."""
    from toggledyn.model.elements import GROUND

    body, point = split_ref(ref, ref)
    if body == GROUND:
        return body, mech.ground[point]
    b = mech.body(body)
    return body, (b.cg if point == "cg" else b.points[point])


def _check_geometry(mech: Mechanism) -> None:
    """Zero-length links and coincident ground pivots of one assembly are errors: the
    linkage they describe cannot be assembled or is singular everywhere; so are pins of
    one body whose radii overlap (a friction circle larger than the link)."""
    from toggledyn.model.elements import GROUND, Revolute

    pins = [j for j in mech.joints if isinstance(j, Revolute)]
    parent = {b.name: b.name for b in mech.bodies}

    def root(n: str) -> str:
        while parent[n] != n:
            n = parent[n]
        return n

    for j in mech.joints:
        ends = [split_ref(r, r)[0] for r in ((j.a, j.b) if isinstance(j, Revolute)
                                             else (j.guide, j.slider))]
        if GROUND not in ends:
            parent[root(ends[0])] = root(ends[1])
    used: dict[tuple[str, str], list[tuple[str, str, tuple[float, float], float]]] = {}
    for j in pins:
        ba, _ = split_ref(j.a, j.a)
        bb, _ = split_ref(j.b, j.b)
        for ref, other in ((j.a, bb), (j.b, ba)):
            body, xy = _point_xy(mech, ref)
            group = root(other) if body == GROUND else body
            used.setdefault((body, group), []).append((j.name, ref, xy, j.pin_radius))
    for (body, _group), items in used.items():
        for (j1, r1, p1, rad1), (j2, r2, p2, rad2) in itertools.combinations(items, 2):
            d = math.dist(p1, p2)
            if r1 != r2 and body != GROUND and d > COINCIDENT and rad1 + rad2 > d:
                raise ModelError(
                    f"the pins of joints {j1} and {j2} would overlap: their pin radii "
                    f"({rad1 * 1e3:.4g} mm and {rad2 * 1e3:.4g} mm) add up to more than the "
                    f"{d * 1e3:.4g} mm between {r1} and {r2}; give the real pin radii",
                    f"joint {j2}.pin_radius")
            if r1 != r2 and d <= COINCIDENT:
                if body == GROUND:
                    raise ModelError(
                        f"the ground pivots {r1} (joint {j1}) and {r2} (joint {j2}) of one "
                        "assembly coincide: the linkage between them has zero length; move "
                        "one of them", f"joint {j2}")
                raise ModelError(
                    f"zero-length link: its pivots {r1} (joint {j1}) and {r2} (joint {j2}) are "
                    "at the same place; give the points their real positions", f"body {body}")


def _shares_checks_with(mech: Mechanism, base: Mechanism | None) -> bool:
    """Whether ``mech`` may skip the checks of the elements it shares with ``base``, an
    already checked model: the checks of one element read its own values and the
    names, kinds and points of the others, so ``mech`` must have ``base``'s bodies and
    ground (the same objects) and elements of the same kinds and names in the same
    order (the ground points: equal)."""
    if base is None or base is mech:
        return False
    if mech.bodies is not base.bodies or mech.ground != base.ground:
        return False
    for attr in ("joints", "forces", "hard_stops", "contacts", "operations"):
        mine, theirs = getattr(mech, attr), getattr(base, attr)
        if mine is theirs:
            continue
        if len(mine) != len(theirs) or any(
                type(a) is not type(b) or a.name != b.name
                for a, b in zip(mine, theirs, strict=True)):
            return False
    return True


def _same_pins(mech: Mechanism, base: Mechanism) -> bool:
    """Whether every joint of ``mech`` has the references and pin radius of ``base``'s
    joint in its place (what :func:`_check_geometry` reads of the joints)."""
    if mech.joints is base.joints:
        return True
    return all(a is b or (getattr(a, "a", None) == getattr(b, "a", None)
                          and getattr(a, "b", None) == getattr(b, "b", None)
                          and getattr(a, "guide", None) == getattr(b, "guide", None)
                          and getattr(a, "slider", None) == getattr(b, "slider", None)
                          and getattr(a, "pin_radius", None) == getattr(b, "pin_radius", None))
               for a, b in zip(mech.joints, base.joints, strict=True))


def check_mechanism(mech: Mechanism) -> None:
    """Validate names, references and values of ``mech``; raise :class:`ModelError`.

    Inside ``CHECKED_BASE.set(base)`` (a design variant of the checked model ``base``),
    the elements ``mech`` shares with ``base`` are not checked again when
    :func:`_shares_checks_with` allows it; the others are checked in full."""
    from toggledyn.model.elements import (
        GROUND,
        Damper,
        Force,
        Prismatic,
        Revolute,
        RotaryDamper,
        Spring,
        Torque,
        TorsionSpring,
    )

    if not mech.bodies:
        raise ModelError("a mechanism needs at least one moving body", mech.name)
    base = CHECKED_BASE.get()
    share = _shares_checks_with(mech, base)

    def fresh(attr: str) -> Sequence[Any]:
        """The elements of ``mech.<attr>`` to check: all, or those not shared with
        ``base`` (names and kinds are base's then, so the name checks pass as there)."""
        mine = getattr(mech, attr)
        if not share:
            return mine
        return [x for x, y in zip(mine, getattr(base, attr), strict=True) if x is not y]

    seen: dict[str, str] = {}
    groups = () if share else (("body", mech.bodies), ("joint", mech.joints),
                               ("force element", mech.forces))
    for kind, items in groups:
        for item in items:
            if not item.name or not isinstance(item.name, str):
                raise ModelError(f"every {kind} needs a non-empty name", f"{kind} {shown(item)}")
            if len(item.name) > MAX_NAME:
                raise ModelError(f"names may have at most {MAX_NAME} characters, got "
                                 f"{shown(item.name)}", f"{kind} {shown(item.name, 40)}")
            if "." in item.name:
                raise ModelError(f"names may not contain '.', got {shown(item.name)}",
                                 f"{kind} {item.name}")
            if item.name in seen:
                raise ModelError(
                    f"duplicate name {shown(item.name)}: already used by a {seen[item.name]}; "
                    "names of bodies, joints and force elements must be unique",
                    f"{kind} {item.name}",
                )
            seen[item.name] = kind
    if GROUND in seen:
        raise ModelError(f"'{GROUND}' is reserved for the fixed frame", f"{seen[GROUND]} {GROUND}")
    for g in mech.gravity:
        _finite(g, f"{mech.name}.gravity")
    for pname, xy in () if share else mech.ground.items():
        for v in xy:
            _finite(v, f"ground.{pname}")

    for b in fresh("bodies"):
        where = f"body {b.name}"
        for v in (*b.cg, *b.pose, b.mass, b.inertia):
            _finite(v, where)
        for pname, xy in b.points.items():
            for v in xy:
                _finite(v, f"{where}.points.{pname}")
        if b.mass <= 0:
            raise ModelError(
                f"mass must be > 0 kg, got {shown(b.mass)}; give the link's real mass "
                "(a small value for a nearly massless link)", where)
        if b.inertia < 0:
            raise ModelError(
                f"centroidal inertia must be >= 0 kg*m^2, got {shown(b.inertia)}", where)

    joints = {j.name: j for j in mech.joints}
    for j in fresh("joints"):
        where = f"joint {j.name}"
        if isinstance(j, Revolute):
            check_point(mech, j.a, where + ".a")
            check_point(mech, j.b, where + ".b")
            if split_ref(j.a, where)[0] == split_ref(j.b, where)[0]:
                raise ModelError("both ends are on the same body", where)
            for v in (j.pin_radius, j.mu):
                _finite(v, where)
            if j.pin_radius < 0:
                raise ModelError(f"pin_radius must be >= 0 m, got {shown(j.pin_radius)}", where)
        elif isinstance(j, Prismatic):
            check_point(mech, j.guide, where + ".guide")
            check_point(mech, j.slider, where + ".slider")
            if split_ref(j.guide, where)[0] == split_ref(j.slider, where)[0]:
                raise ModelError("guide and slider are on the same body", where)
            if math.hypot(*j.axis) < 1e-12:
                raise ModelError("axis must be a non-zero vector, e.g. [1, 0]", where)
            if j.length < 0:
                raise ModelError(f"length must be >= 0 m, got {shown(j.length)}", where)
        else:
            raise ModelError(f"unknown joint type {type(j).__name__}", where)
        mu_s = j.mu_static
        for label, mu in (("mu", j.mu), ("mu_static", mu_s)):
            if mu is not None and not (MU_RANGE[0] <= mu <= MU_RANGE[1]):
                raise ModelError(
                    f"{label} must lie in [{MU_RANGE[0]:g}, {MU_RANGE[1]:g}] (dry friction "
                    f"coefficients of machine elements are about 0.05 to 0.8), got {shown(mu)}; "
                    "beyond it the friction-coupled motion is indeterminate (self-locking)",
                    f"{where}.{label}")
        if j.viscous < 0:
            raise ModelError(f"viscous must be >= 0, got {shown(j.viscous)}", where + ".viscous")
        if isinstance(j, Revolute) and (j.mu > 0 or (mu_s or 0) > 0) and j.pin_radius <= 0:
            raise ModelError("a friction coefficient needs pin_radius > 0 (the friction "
                             "circle radius); give the pin radius", where)

    if not (share and _same_pins(mech, base)):  # type: ignore[arg-type]
        _check_geometry(mech)

    for f in fresh("forces"):
        where = f"force element {f.name}"
        if isinstance(f, Spring):
            where = f"spring {f.name}"
            check_point(mech, f.a, where + ".a")
            check_point(mech, f.b, where + ".b")
            _finite(f.stiffness, where)
            if f.stiffness < 0:
                raise ModelError(f"stiffness must be >= 0 N/m, got {shown(f.stiffness)}", where)
            if f.mode not in ("both", "tension", "compression"):
                raise ModelError(
                    f"mode must be 'both', 'tension' or 'compression', got {shown(f.mode)}", where)
            if f.gap < 0:
                raise ModelError(f"gap must be >= 0 m, got {shown(f.gap)}", where)
            if f.role not in ("", "closing", "opening", "contact"):
                raise ModelError(f"role must be 'closing', 'opening', 'contact' or empty, got "
                                 f"{shown(f.role)}", where)
            if (f.free_length is None) == (f.preload is None):
                raise ModelError("give exactly one of free_length and preload", where)
            if f.free_length is not None and f.free_length < 0:
                raise ModelError(f"free_length must be >= 0 m, got {shown(f.free_length)}", where)
            if f.preload is not None and f.mode != "both" and f.preload < 0:
                raise ModelError(
                    f"preload of a {f.mode} spring is a force magnitude and must be >= 0 N", where)
            if f.table is not None:
                rows = list(f.table)
                if len(rows) < 2:
                    raise ModelError("a force-deflection table needs at least two rows", where)
                xs = [r[0] for r in rows]
                if any(b <= a for a, b in itertools.pairwise(xs)):
                    raise ModelError("table deflections must be strictly increasing", where)
            elif f.stiffness == 0:
                raise ModelError("a linear spring needs stiffness > 0 (or a table)", where)
        elif isinstance(f, TorsionSpring | RotaryDamper):
            kind = "torsion spring" if isinstance(f, TorsionSpring) else "rotary damper"
            where = f"{kind} {f.name}"
            if f.joint not in joints:
                raise ModelError(f"unknown joint {shown(f.joint)}", where)
            if not isinstance(joints[f.joint], Revolute):
                raise ModelError(f"joint {shown(f.joint)} must be revolute", where)
            if isinstance(f, TorsionSpring):
                if f.stiffness <= 0:
                    raise ModelError(f"stiffness must be > 0 N*m/rad, got "
                                     f"{shown(f.stiffness)}", where)
                if (f.free_angle is None) == (f.preload is None):
                    raise ModelError("give exactly one of free_angle and preload", where)
            elif f.damping < 0:
                raise ModelError(f"damping must be >= 0, got {shown(f.damping)}", where)
        elif isinstance(f, Force):
            check_point(mech, f.point, where + ".point")
        elif isinstance(f, Torque):
            if f.body not in {b.name for b in mech.bodies}:
                raise ModelError(f"unknown body {shown(f.body)}", where)
            known = {b.name for b in mech.bodies} | {GROUND}
            if f.reaction is not None and f.reaction not in known:
                raise ModelError(f"unknown reaction body {shown(f.reaction)}", where)
        elif isinstance(f, Damper):
            where = f"damper {f.name}"
            check_point(mech, f.a, where + ".a")
            check_point(mech, f.b, where + ".b")
            if f.damping < 0:
                raise ModelError(f"damping must be >= 0 N*s/m, got {shown(f.damping)}", where)
        else:
            raise ModelError(f"unknown force element type {type(f).__name__}", where)

    from toggledyn.model.channels import parse_output

    for hs in fresh("hard_stops"):
        where = f"hard stop {hs.name}"
        if hs.name in seen:
            raise ModelError(f"duplicate name {shown(hs.name)}", where)
        ch = parse_output(mech, hs.output, f"{where}.output")
        if ch.kind == "omega" or (ch.kind == "spring" and ch.args[1] == "force"):
            raise ModelError("a stop must act on a position channel (theta, a joint "
                             "coordinate, a point coordinate, a body angle or a spring length)",
                             where)
        if (hs.min is None) == (hs.max is None):
            raise ModelError("give exactly one of min and max", where)
        if not 0.0 <= hs.restitution <= 1.0:
            raise ModelError(f"restitution must be in [0, 1], got {shown(hs.restitution)}", where)
        if hs.rest_speed <= 0:
            raise ModelError("rest_speed must be > 0", where)
        if hs.wave_speed is not None and hs.wave_speed <= 0:
            raise ModelError("wave_speed must be > 0 m/s", where)
        if hs.radius is not None and not hs.radius > 0:
            raise ModelError(f"radius must be > 0 m, got {shown(hs.radius)}", where + ".radius")

    for c in fresh("contacts"):
        where = f"contact {c.name}"
        if c.name in seen or "." in c.name:
            raise ModelError(f"duplicate or malformed name {shown(c.name)} (names are unique and "
                             "contain no '.')", where)
        seen[c.name] = "contact"
        check_point(mech, c.a, where + ".a")
        check_point(mech, c.b, where + ".b")
        for v in (c.stiffness, c.exponent, c.restitution, c.clearance, c.rest_speed):
            _finite(v, where)
        if not c.stiffness > 0:
            raise ModelError(f"stiffness must be > 0 N/m^n, got {shown(c.stiffness)}", where)
        if not 1.0 <= c.exponent <= 3.0:
            raise ModelError(f"exponent must be in [1, 3] (1.5 for Hertz), got {shown(c.exponent)}",
                             where)
        if c.law not in ("hunt-crossley", "lankarani-nikravesh", "flores"):
            raise ModelError(f"law must be 'hunt-crossley', 'lankarani-nikravesh' or 'flores', "
                             f"got {shown(c.law)}", where)
        lo = 0.0 if c.law != "flores" else 1e-3
        if not lo <= c.restitution <= 1.0:
            raise ModelError(f"restitution must be in [{lo:g}, 1] for the {c.law} law, got "
                             f"{shown(c.restitution)}" + ("; for a plastic touch use a hard stop "
                                                    "with restitution 0" if lo else ""), where)
        if c.rest_speed <= 0:
            raise ModelError("rest_speed must be > 0 m/s", where)
        if c.axis is not None:
            n = math.hypot(*c.axis)
            if not abs(n - 1.0) < 1e-9:
                raise ModelError(f"axis must be a unit vector, got {shown(c.axis)} "
                                 f"(length {n:.6g})", where)

    op_names: set[str] = set()
    for op in fresh("operations"):
        where = f"operation {op.name}"
        if op.name in op_names:
            raise ModelError("duplicate operation name", where)
        op_names.add(op.name)
        if op.coordinate not in joints:
            known = ", ".join(joints) or "none"
            raise ModelError(
                f"coordinate must name a joint, got {shown(op.coordinate)}; joints are: "
                f"{known}", where)
        for v in (op.theta0, op.omega0, op.t_end, op.offset):
            _finite(v, where)
        if op.t_end <= 0:
            raise ModelError(f"t_end must be > 0 s, got {shown(op.t_end)}", where)
        bodies = {b.name for b in mech.bodies}
        for lb in op.locked:
            if lb not in bodies:
                raise ModelError(f"locked body {shown(lb)} is not a body of the model", where)
        if op.output is not None:
            parse_output(mech, op.output, f"{where}.output")
        for s in op.stops:
            parse_output(mech, s.output, f"{where}.stops")
            if s.direction not in (-1, 0, 1):
                raise ModelError("stop direction must be -1, 0 or +1", where)
        for a in op.assemblies:
            if a.coordinate not in joints:
                raise ModelError(f"assembly coordinate must name a joint, got "
                                 f"{shown(a.coordinate)}", where + ".assemblies")
            for v in (a.omega0, a.offset) + ((a.theta0,) if a.theta0 is not None else ()):
                _finite(v, where + ".assemblies")
        if op.start not in ("previous", "declared"):
            raise ModelError(f"start must be 'previous' or 'declared', got "
                             f"{shown(op.start)}", where)
    op_names |= {op.name for op in mech.operations}
    if mech.breaker is not None and not (share and mech.breaker is base.breaker):  # type: ignore[union-attr]
        br = mech.breaker
        where = "breaker"
        if not br.poles:
            raise ModelError("a breaker needs at least one pole", where)
        touch_names = {c.name for c in mech.contacts} | {h.name for h in mech.hard_stops}
        for pole in br.poles:
            ch = parse_output(mech, pole.travel, f"{where}.poles.{pole.name}.travel")
            if ch.kind in ("omega", "theta"):
                raise ModelError("travel must be a position channel of the moving contact, "
                                 "e.g. 'joint.NAME.coordinate'", f"{where}.poles.{pole.name}")
            if pole.touch not in touch_names:
                raise ModelError("touch must name a contact or hard stop, got "
                                 f"{shown(pole.touch)}; "
                                 f"there are: {', '.join(sorted(touch_names)) or 'none'}",
                                 f"{where}.poles.{pole.name}.touch")
        for label, opname in (("closing", br.closing), ("opening", br.opening)):
            if opname is not None and opname not in op_names:
                raise ModelError(f"{label} operation {shown(opname)} is not an operation of the "
                                 f"model; operations: {', '.join(sorted(op_names))}", where)
        if br.recharge_time is not None and not br.recharge_time > 0.0:
            raise ModelError(f"recharge_time must be a positive time such as '10 s', got "
                             f"{shown(br.recharge_time)} s", f"{where}.recharge_time")
        for label, win in (("closing_window", br.closing_window),
                           ("opening_window", br.opening_window)):
            if win is not None and not (win[0] < win[1]):
                raise ModelError(f"{label} must be [from, to] with from < to (m of travel), "
                                 f"got {shown(win)}", where)
