"""The frozen description of a planar mechanism (SI units, radians).

A :class:`Mechanism` holds bodies, ground points, joints, force elements and operations.
It is never changed by an analysis: design variants are new objects made with
:func:`dataclasses.replace` (see :func:`toggledyn.model.variant`).

Geometry convention
-------------------
Every body has its own frame.  Its points and its centre of gravity are given in that
frame, and ``pose`` places the frame in the global frame in the *drawing position*
(the position the designer drew; it is the starting guess for assembly).  The default
pose ``(0, 0, 0)`` means "the body frame coincides with the global frame when drawn",
so a mechanism may simply be drawn in global coordinates.  A body's *angle* is the
rotation of its frame from the global x axis, so in the drawing position it equals
``pose[2]``.

Point references are strings ``"body.point"``; ground points are ``"ground.NAME"``.
"""

from __future__ import annotations

import contextvars
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Literal

#: set while a variant is built in several steps (see design.execute.apply_design)
_DEFER_CHECK: contextvars.ContextVar[bool] = contextvars.ContextVar("defer_check",
                                                                 default=False)

GROUND = "ground"

Vec2 = tuple[float, float]


def _freeze_points(obj: object, name: str) -> None:
    pts = getattr(obj, name)
    frozen = MappingProxyType({str(k): (float(v[0]), float(v[1])) for k, v in dict(pts).items()})
    object.__setattr__(obj, name, frozen)


@dataclass(frozen=True)
class Body:
    """A rigid link.

    Attributes
    ----------
    name: unique name.
    mass: kg, > 0.
    inertia: centroidal moment of inertia about the out-of-plane axis, kg·m², ≥ 0.
    cg: centre of gravity in the body frame, m.
    points: named points in the body frame, m.
    pose: (x m, y m, angle rad) of the body frame in the drawing position.
    """

    name: str
    mass: float
    inertia: float
    cg: Vec2 = (0.0, 0.0)
    points: Mapping[str, Vec2] = field(default_factory=dict)
    pose: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        _freeze_points(self, "points")
        object.__setattr__(self, "cg", (float(self.cg[0]), float(self.cg[1])))
        object.__setattr__(self, "pose", tuple(float(v) for v in self.pose))


@dataclass(frozen=True)
class Revolute:
    """A pin joint joining point ``a`` to point ``b`` (``"body.point"`` strings).

    ``pin_radius`` (m) is the journal radius used for Coulomb friction; ``mu`` the
    friction coefficient (kinetic), ``mu_static`` the static one (defaults to ``mu``);
    ``viscous`` an optional viscous friction coefficient (N·m·s/rad).
    """

    name: str
    a: str
    b: str
    pin_radius: float = 0.0
    mu: float = 0.0
    mu_static: float | None = None
    viscous: float = 0.0


@dataclass(frozen=True)
class Prismatic:
    """A sliding joint: point ``slider`` of one body moves along a line of another.

    ``guide`` is a point on the guide line (``"body.point"``, may be ground);
    ``axis`` the line's direction in the guide body's frame (normalized on use).
    The slider body keeps its angle relative to the guide body.  The joint's
    displacement is the distance from ``guide`` to ``slider`` measured along ``axis``.
    ``length`` (m) is the slider's bearing length: with a length, the moment the joint
    carries is taken by two edge loads whose friction adds up; ``mu`` / ``mu_static``
    the kinetic / static friction coefficients, ``viscous`` (N·s/m) a viscous term.
    """

    name: str
    guide: str
    slider: str
    axis: Vec2 = (1.0, 0.0)
    length: float = 0.0
    mu: float = 0.0
    mu_static: float | None = None
    viscous: float = 0.0


Joint = Revolute | Prismatic


def joint_rubs(joint: Joint) -> bool:
    """Whether ``joint`` has any friction: a kinetic or static Coulomb coefficient or a
    viscous term above zero."""
    return joint.mu > 0 or (joint.mu_static or 0.0) > 0 or joint.viscous > 0

SpringMode = Literal["both", "tension", "compression"]


@dataclass(frozen=True)
class Spring:
    """A spring between two points.

    The force is along the line joining the points; positive force is tension.
    Deflection δ = L − free_length (positive = stretched).

    * ``mode="both"``: force k·δ (or the table) for either sign of δ;
    * ``mode="tension"``: acts only when stretched by more than ``gap``: k·(δ − gap);
    * ``mode="compression"``: acts only when compressed by more than ``gap``.

    Give either ``free_length`` (m) or ``preload`` (N, force magnitude at the start of
    the first operation; for ``mode="both"`` signed, positive = tension).  ``table``
    replaces the linear law by a force–deflection table ((δ m, F N) pairs, piecewise
    linear, end slopes extrapolated); deflection there means compression for
    ``mode="compression"`` and elongation otherwise, force its magnitude.
    """

    name: str
    a: str
    b: str
    stiffness: float = 0.0
    free_length: float | None = None
    preload: float | None = None
    mode: SpringMode = "both"
    gap: float = 0.0
    table: tuple[tuple[float, float], ...] | None = None
    role: str = ""


@dataclass(frozen=True)
class TorsionSpring:
    """A torsional spring at a revolute joint.

    Torque −k·(φ_rel − free_angle) acts on the joint's ``b`` body and the opposite on
    its ``a`` body, φ_rel being the angle of body b minus the angle of body a (rad).
    Give ``free_angle`` (rad) or ``preload`` (N·m at the start of the first operation;
    positive = tending to increase φ_rel).
    """

    name: str
    joint: str
    stiffness: float
    free_angle: float | None = None
    preload: float | None = None


@dataclass(frozen=True)
class Force:
    """A constant force (N, global components) applied at a point ``"body.point"``."""

    name: str
    point: str
    fx: float = 0.0
    fy: float = 0.0


@dataclass(frozen=True)
class Torque:
    """A constant torque (N·m, counter-clockwise positive) on ``body``.

    With ``reaction`` set to another body the opposite torque acts on that body
    (a motor or spring torque between two links).
    """

    name: str
    body: str
    torque: float
    reaction: str | None = None


@dataclass(frozen=True)
class Damper:
    """A linear damper between two points: tension force c·dL/dt (N·s/m)."""

    name: str
    a: str
    b: str
    damping: float


@dataclass(frozen=True)
class RotaryDamper:
    """A rotational damper at a revolute joint: torque −c·dφ_rel/dt (N·m·s/rad)."""

    name: str
    joint: str
    damping: float


ForceElement = Spring | TorsionSpring | Force | Torque | Damper | RotaryDamper


@dataclass(frozen=True)
class HardStop:
    """A rigid stop on a channel (the toggle-pin stop, an open-position buffer).

    The channel ``output`` (``"theta"``, ``"joint.NAME.coordinate"``,
    ``"point.BODY.POINT.x"``, ``"spring.NAME.length"``, ...) may not go below ``min`` or
    above ``max`` (give one).  At an impact the generalized velocity reverses with the
    coefficient of ``restitution`` e (0 = no rebound, 1 = elastic); the loss is
    ½ I(θ)(θ'₋² − θ'₊²).  When the rebound speed falls below ``rest_speed`` (in the
    channel's unit per second) the mechanism comes to rest on the stop (chattering is
    ended).  ``wave_speed`` (m/s), when given, splits the loss by Rayleigh's estimate
    (the paper's eq. 9) into elastic vibration and deformation; for an angular channel
    ``radius`` (m) converts the angular speed at impact into a contact speed.
    A ``latch`` acts only once the channel has come into the allowed range (a catch
    that drops in behind the moving part): until then it is passed freely; its
    arming is the event "latched".
    """

    name: str
    output: str
    min: float | None = None
    max: float | None = None
    restitution: float = 0.0
    rest_speed: float = 1e-4
    wave_speed: float | None = None
    radius: float | None = None
    latch: bool = False


ContactLaw = Literal["hunt-crossley", "lankarani-nikravesh", "flores"]


@dataclass(frozen=True)
class Contact:
    """A compliant unilateral contact between two points (``"body.point"``, either may
    be on ground or on a body of another assembly).

    The gap is ``axis · (P_b − P_a) − clearance`` when ``axis`` (a global unit
    direction) is given, else the distance ``|P_b − P_a| − clearance`` (two round
    bodies).  While the gap δ is negative (penetration δ = −gap) the contact pushes
    b along +axis (apart) and a the opposite way with

        F = k δⁿ (1 + χ δ'/v⁻),   F ≥ 0,

    ``k`` = ``stiffness`` (N/mⁿ), ``n`` = ``exponent`` (1.5 Hertz, 1 linear), v⁻ the
    approach speed at touch (at least ``rest_speed`` m/s: the law is singular as v⁻ → 0,
    and a resting contact would be damped without bound) and χ from the coefficient of
    ``restitution`` e by the chosen ``law``: Hunt–Crossley 3(1−e)/2,
    Lankarani–Nikravesh 3(1−e²)/4, Flores 8(1−e)/(5e) (best for low e).
    """

    name: str
    a: str
    b: str
    stiffness: float
    exponent: float = 1.5
    restitution: float = 0.5
    law: ContactLaw = "flores"
    axis: Vec2 | None = None
    clearance: float = 0.0
    rest_speed: float = 0.1


@dataclass(frozen=True)
class AssemblyStart:
    """The coordinate and start state of a further one-degree-of-freedom assembly of
    an operation (a moving contact on its guide, say): ``coordinate`` a joint of that
    assembly; ``theta0`` (rad or m) or None to start in static equilibrium under the
    forces acting at the start; ``omega0`` its rate."""

    coordinate: str
    theta0: float | None = None
    omega0: float = 0.0
    offset: float = 0.0


@dataclass(frozen=True)
class StopCondition:
    """Ends (or only marks, with ``terminal=False``) an integration when ``output``
    crosses ``value``.

    ``output`` is a channel name (see :mod:`toggledyn.model.channels`): ``"theta"``,
    ``"omega"``, ``"body.NAME.angle"``, ``"body.NAME.x"``, ``"point.BODY.POINT.y"``,
    ``"spring.NAME.length"``, ``"spring.NAME.force"``, ``"joint.NAME.coordinate"``.
    ``direction``: +1 only rising crossings, −1 only falling, 0 both.
    """

    output: str
    value: float
    direction: int = 0
    terminal: bool = True
    name: str | None = None

    @property
    def label(self) -> str:
        return self.name or f"{self.output}={self.value:g}"


@dataclass(frozen=True)
class Operation:
    """One motion of the mechanism (one degree of freedom per assembly unless
    ``free_coordinates`` name more).

    ``coordinate`` names the joint whose relative angle (revolute: angle of body b
    minus angle of body a, plus ``offset``) or displacement (prismatic, plus
    ``offset``) is the generalized coordinate θ.  ``locked`` bodies are held fixed at
    their drawing pose (a latch acting as ground).  The motion starts at θ = ``theta0``
    with θ' = ``omega0`` and runs to ``t_end`` s or a terminal stop condition.
    ``output`` names the channel that is the operation's useful motion (e.g.
    ``"body.rocker.angle"`` or ``"point.plunger.C.x"``), shown as "output travel".
    ``assemblies`` gives the coordinates of further one-DOF assemblies moving in the
    same operation, coupled to the first only by force elements and contacts (a
    moving contact on its own guide); an assembly of one body on one joint needs no
    entry.  ``start`` (in a sequence): ``"previous"`` starts from the state the
    previous operation left, ``"declared"`` from ``theta0`` after a *return* (the
    charging motor and the latch reset bring the linkage back; their work is booked).
    ``rtol``, ``atol``, ``max_step`` (s) and ``t_out`` (explicit output times, s): the
    adaptive integrator's settings for this operation (None: the engine's defaults);
    the API's and the command line's own settings take precedence.
    """

    name: str
    coordinate: str
    theta0: float
    omega0: float = 0.0
    t_end: float = 0.1
    offset: float = 0.0
    locked: tuple[str, ...] = ()
    stops: tuple[StopCondition, ...] = ()
    description: str = ""
    output: str | None = None
    assemblies: tuple[AssemblyStart, ...] = ()
    start: Literal["previous", "declared"] = "previous"
    rtol: float | None = None
    atol: float | None = None
    max_step: float | None = None
    t_out: tuple[float, ...] | None = None
    #: further independent coordinates of assemblies with more than one degree of
    #: freedom (revolute joints; ``theta0`` None: from the start configuration): the
    #: assembly that holds the joint moves with one coordinate more per entry
    free_coordinates: tuple[AssemblyStart, ...] = ()


@dataclass(frozen=True)
class Pole:
    """One moving contact of a breaker: ``travel`` the channel of its position (m,
    e.g. ``"joint.pole_guide.coordinate"``), increasing towards closed; ``touch`` the
    contact or hard stop whose engagement is contact touch."""

    name: str
    travel: str
    touch: str


@dataclass(frozen=True)
class Breaker:
    """What makes a mechanism a circuit breaker: its poles, its closing and opening
    operations and the travel windows (m, as travel from the open position) over which
    average closing and opening speeds are taken (None: 10 %–90 % of the stroke);
    ``tolerances``: the analyser's windows from ``[breaker.tolerances]``
    (:class:`toggledyn.model.tolerances.ToleranceSpec`), or None; ``recharge_time``:
    the charging motor's time to recharge the closing spring after a closing (s), or
    None when the model does not declare it (operating sequences then do not check
    their dead times against it)."""

    poles: tuple[Pole, ...]
    closing: str | None = None
    opening: str | None = None
    closing_window: tuple[float, float] | None = None
    opening_window: tuple[float, float] | None = None
    tolerances: Any = None
    recharge_time: float | None = None

    def kind_of(self, operation: str | None) -> str | None:
        """``"closing"`` or ``"opening"`` when ``operation`` is the table's closing or
        opening operation, else None."""
        if operation is not None and operation == self.closing:
            return "closing"
        if operation is not None and operation == self.opening:
            return "opening"
        return None


@dataclass(frozen=True)
class Mechanism:
    """A complete planar mechanism description (SI units, radians)."""

    name: str
    bodies: tuple[Body, ...]
    joints: tuple[Joint, ...]
    ground: Mapping[str, Vec2] = field(default_factory=dict)
    forces: tuple[ForceElement, ...] = ()
    operations: tuple[Operation, ...] = ()
    hard_stops: tuple[HardStop, ...] = ()
    gravity: Vec2 = (0.0, 0.0)
    description: str = ""
    contacts: tuple[Contact, ...] = ()
    breaker: Breaker | None = None

    def __post_init__(self) -> None:
        _freeze_points(self, "ground")
        object.__setattr__(self, "bodies", tuple(self.bodies))
        object.__setattr__(self, "joints", tuple(self.joints))
        object.__setattr__(self, "forces", tuple(self.forces))
        object.__setattr__(self, "operations", tuple(self.operations))
        object.__setattr__(self, "hard_stops", tuple(self.hard_stops))
        object.__setattr__(self, "contacts", tuple(self.contacts))
        object.__setattr__(self, "gravity", (float(self.gravity[0]), float(self.gravity[1])))
        if _DEFER_CHECK.get():
            return  # a variant being built in steps: the caller checks the last one
        from toggledyn.model.validation import check_mechanism

        check_mechanism(self)

    # -- display (the drawing is made by the report layer, imported on use) -------
    def __repr__(self) -> str:
        ops = ", ".join(o.name for o in self.operations) or "none"
        return (f"<Mechanism {self.name!r}: {len(self.bodies)} bodies, {len(self.joints)} "
                f"joints, {len(self.forces)} force elements, {len(self.contacts)} contacts, "
                f"{len(self.hard_stops)} hard stops; operations: {ops}>")

    def plot(self, ax: object = None, **kw: object) -> object:
        """Draw the mechanism (default: its drawing position) and return the matplotlib
        axes; see :func:`toggledyn.report.draw.draw` for ``operation``, ``pose``,
        ``labels``, ``dimensions``."""
        from toggledyn.report.draw import draw

        return draw(self, ax, **kw)  # type: ignore[arg-type]

    def _repr_html_(self) -> str:
        """Jupyter: a summary table and the drawing (inline PNG when matplotlib is
        installed)."""
        from toggledyn.report.notebook import mechanism_html

        return mechanism_html(self)

    # -- look-ups ---------------------------------------------------------------
    def body(self, name: str) -> Body:
        for b in self.bodies:
            if b.name == name:
                return b
        raise KeyError(name)

    def joint(self, name: str) -> Joint:
        for j in self.joints:
            if j.name == name:
                return j
        raise KeyError(name)

    def force(self, name: str) -> ForceElement:
        for f in self.forces:
            if f.name == name:
                return f
        raise KeyError(name)

    def operation(self, name: str | None = None) -> Operation:
        """The operation called ``name`` (the first one when ``name`` is None)."""
        from toggledyn.errors import ModelError
        from toggledyn.model.units import shown

        if not self.operations:
            raise ModelError("the model declares no operation; add an [[operations]] table",
                             self.name)
        if name is None:
            return self.operations[0]
        for op in self.operations:
            if op.name == name:
                return op
        known = ", ".join(o.name for o in self.operations)
        raise ModelError(f"no operation named {shown(name)}; the model has: {known}", self.name)
