"""Operations with several one-degree-of-freedom assemblies coupled by forces and contacts.

A circuit breaker's closing is not one rigid chain: the linkage drives the moving
contact of each pole through its contact spring, and each moving contact slides on its
own guide, touches the fixed contact, bounces and is pressed home.  Here the bodies that
move in an operation are split into *assemblies* — the connected groups of bodies
joined by joints.  Each is a one-DOF mechanism with its own generalized coordinate θₖ
and equation Iₖ θₖ'' + Cₖ θₖ'² = Mₖ (its own :class:`~toggledyn.dynamics.Dynamics`),
and they act on one another only through *coupling elements*: springs and dampers whose
two ends lie in different assemblies, and compliant :class:`~toggledyn.model.Contact`
elements.  A coupling force F at a point P of assembly k adds F·∂P/∂θₖ to Mₖ and its
wrench to the body loads used for the joint reactions and friction.

Discrete events, each one assembly at a time:

* impacts on hard stops (eq. 10 generalized: Δθₖ' by the restitution, loss
  ½ Iₖ(θₖ'₋² − θₖ'₊²)); a rebound below the stop's rest speed ends chattering: the
  assembly is *held* on the stop while the net moment pushes it there, and released
  when it pulls away;
* latches (hard stops that arm once passed);
* compliant contacts engaging (the approach speed is kept for the damping law) and
  separating; spring engagement points; friction kinks — all integrated up to, then
  restarted (the force law is not smooth there);
* stalls of an assembly with dry friction: static friction holds it (held until the
  moment exceeds the static capacity) or the motion reverses;
* lock-up (end of the run).

The state is (θ₁…θₙ, θ₁'…θₙ', E_d, E_c,1…, E_f,1…): damper loss, each contact's
dissipated energy and each joint's friction loss (J), integrated alongside so the books
close.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import root

from toggledyn.dynamics.forces import ForceEval, ForceSet, free_lengths_from
from toggledyn.dynamics.generalized import Dynamics, MultiDynamics
from toggledyn.dynamics.guards import GuardedRhs, Limits, describe_coordinate
from toggledyn.dynamics.impacts import rayleigh_split
from toggledyn.dynamics.kinetostatics import REL_RATE_NOISE, KinetoState, Kinetostatics
from toggledyn.errors import FrictionLockError, LockupError, ModelError, SimulationError
from toggledyn.kinematics.channels import coefficient, evaluate
from toggledyn.kinematics.multipath import MultiPath, MultiState
from toggledyn.kinematics.system import KinState, cross
from toggledyn.model.channels import parse_output
from toggledyn.model.elements import (
    GROUND,
    Contact,
    Damper,
    Force,
    HardStop,
    Mechanism,
    Operation,
    Prismatic,
    Revolute,
    RotaryDamper,
    Spring,
    StopCondition,
    Torque,
    TorsionSpring,
)
from toggledyn.result import Event, SimulationResult

#: χ(e) of each contact damping law, F = k δⁿ (1 + χ δ'/v⁻)
CONTACT_LAWS: dict[str, Callable[[float], float]] = {
    "hunt-crossley": lambda e: 1.5 * (1.0 - e),
    "lankarani-nikravesh": lambda e: 0.75 * (1.0 - e * e),
    "flores": lambda e: 8.0 * (1.0 - e) / (5.0 * e),
}


def _joint_bodies(j: Revolute | Prismatic) -> tuple[str, str]:
    ends = (j.a, j.b) if isinstance(j, Revolute) else (j.guide, j.slider)
    return ends[0].split(".")[0], ends[1].split(".")[0]


def _element_bodies(mech: Mechanism, f: object) -> set[str]:
    if isinstance(f, Spring | Damper | Contact):
        return {f.a.split(".")[0], f.b.split(".")[0]}
    if isinstance(f, TorsionSpring | RotaryDamper):
        return set(_joint_bodies(mech.joint(f.joint)))
    if isinstance(f, Force):
        return {f.point.split(".")[0]}
    if isinstance(f, Torque):
        return {f.body} | ({f.reaction} if f.reaction else set())
    return set()  # pragma: no cover


def _channel_bodies(mech: Mechanism, output: str) -> set[str]:
    parts = output.split(".")
    if parts[0] == "body":
        return {parts[1]}
    if parts[0] == "point":
        return {parts[1]}
    if parts[0] == "joint":
        return set(_joint_bodies(mech.joint(parts[1])))
    if parts[0] == "spring":
        return _element_bodies(mech, mech.force(parts[1]))
    return set()


@dataclass(frozen=True)
class Part:
    """One assembly of an operation: its bodies, coordinate joint and start; ``more``
    the further coordinates of an assembly with several degrees of freedom (joint,
    θ₀ or None for the start configuration's, θ₀', offset)."""

    coordinate: str
    bodies: frozenset[str]
    theta0: float | None
    omega0: float
    offset: float
    more: tuple[tuple[str, float | None, float, float], ...] = ()

    @property
    def coordinates(self) -> tuple[str, ...]:
        """Every coordinate joint of the assembly, its first coordinate first."""
        return (self.coordinate, *(m[0] for m in self.more))


#: recent partitions by the identities of their (frozen) mechanism and operation; each
#: entry holds both, so that neither id is reused while it lives
_PARTS: dict[tuple[int, int], tuple[Mechanism, Operation, tuple[Part, ...]]] = {}


def partition(mech: Mechanism, op: Operation) -> list[Part]:
    """The assemblies of operation ``op``: the first holds the operation's coordinate,
    the others follow ``op.assemblies`` (an assembly of one body on one joint needs no
    entry: its joint is its coordinate, and it starts in equilibrium).  Memoized by the
    identity of the (immutable) mechanism and operation: a run asks for it several
    times (the engine's rule, the tables, the coupled operation)."""
    hit = _PARTS.get((id(mech), id(op)))
    if hit is not None and hit[0] is mech and hit[1] is op:
        return list(hit[2])
    parts = _partition(mech, op)
    if len(_PARTS) >= 32:
        _PARTS.pop(next(iter(_PARTS)))
    _PARTS[(id(mech), id(op))] = (mech, op, tuple(parts))
    return list(parts)


def _partition(mech: Mechanism, op: Operation) -> list[Part]:
    """:func:`partition`, computed."""
    locked = set(op.locked)
    free = [b.name for b in mech.bodies if b.name not in locked]
    parent = {b: b for b in free}

    def find(b: str) -> str:
        while parent[b] != b:
            parent[b] = parent[parent[b]]
            b = parent[b]
        return b
    for j in mech.joints:
        ba, bb = _joint_bodies(j)
        if ba in parent and bb in parent:
            parent[find(ba)] = find(bb)
    comps: dict[str, set[str]] = {}
    for b in free:
        comps.setdefault(find(b), set()).add(b)

    def comp_of(joint: str, where: str) -> str:
        moving = [b for b in _joint_bodies(mech.joint(joint)) if b in parent]
        if not moving:
            raise ModelError(f"joint {joint!r} joins two fixed bodies (ground or locked): it "
                             "cannot be a coordinate", where)
        return find(moving[0])
    starts: dict[str, tuple[str, float | None, float, float]] = {}
    primary = comp_of(op.coordinate, f"operation {op.name}")
    starts[primary] = (op.coordinate, op.theta0, op.omega0, op.offset)
    for a in op.assemblies:
        c = comp_of(a.coordinate, f"operation {op.name}.assemblies")
        if c in starts:
            raise ModelError(f"joint {a.coordinate!r} belongs to an assembly that already has "
                             f"the coordinate {starts[c][0]!r}", f"operation {op.name}")
        starts[c] = (a.coordinate, a.theta0, a.omega0, a.offset)
    parts = []
    order = [primary] + [c for c in comps if c != primary]
    for c in order:
        if c not in starts:
            joints = [j.name for j in mech.joints
                      if any(b in comps[c] for b in _joint_bodies(j))]
            if len(joints) != 1:
                raise ModelError(
                    f"the bodies {', '.join(sorted(comps[c]))} move as an assembly of their "
                    f"own; name its coordinate in [[operations.assemblies]] (one of its "
                    f"joints: {', '.join(joints)})", f"operation {op.name}")
            starts[c] = (joints[0], None, 0.0, 0.0)
        coord, th0, om0, off = starts[c]
        more = tuple((a.coordinate, a.theta0, a.omega0, a.offset) for a in op.free_coordinates
                     if comp_of(a.coordinate, f"operation {op.name}.free_coordinates") == c)
        parts.append(Part(coord, frozenset(comps[c]), th0, om0, off, more))
    further = [m[0] for p in parts for m in p.more]
    for a in op.free_coordinates:
        if a.coordinate in {p.coordinate for p in parts} or further.count(a.coordinate) != 1:
            raise ModelError(f"joint {a.coordinate!r} is named twice as a coordinate",
                             f"operation {op.name}.free_coordinates")
    return parts


@dataclass
class _Coupling:
    """A coupling element compiled against the assemblies: each end's assembly index
    (−1: a fixed point) and point index in that assembly's system."""

    element: Spring | Damper | Contact
    ends: tuple[tuple[int, int], tuple[int, int]]
    fixed: tuple[np.ndarray | None, np.ndarray | None]
    free_length: float = 0.0
    chi: float = 0.0


@dataclass
class AsmEval:
    """One assembly at one instant: kinematic state, coupled forces, generalized
    quantities and (with friction) the kinetostatic solution."""

    ks: KinState
    fe: ForceEval
    I: float
    C: float
    alpha: float
    st: KinetoState | None
    #: an assembly with several coordinates: its state (``I`` is then the mass matrix,
    #: ``C`` the velocity terms, ``alpha`` and ``fe.M`` vectors), the stop forces of
    #: the stops it rests on and the kinetostatic solution (also without friction)
    ms: MultiState | None = None
    stop_forces: np.ndarray | None = None
    kst: KinetoState | None = None


@dataclass
class CoupledEval:
    """The whole operation at one instant."""

    asm: list[AsmEval]
    couplings: dict[str, tuple[float, float, float, float, float]]  # gap/length, rate, force, V, P
    potential: float
    damper_power: float
    contact_power: np.ndarray


class CoupledOperation:
    """An operation of ``mech`` compiled as coupled one-DOF assemblies.

    ``free_lengths``: resolved spring free lengths (default: from the preloads at the
    start of the model's first operation, with equilibrium starts solved);
    ``theta0s``: start coordinates by coordinate joint name (override the operation's);
    ``guesses``: start guesses of the assemblies that start in static equilibrium, by
    coordinate joint name (default: their drawn coordinates);
    ``configurations``: start body coordinates q of assemblies with several coordinates,
    by their first coordinate's joint (default: the drawing position), the configuration
    their branch is followed from.
    """

    def __init__(self, mech: Mechanism, operation: Operation | str | None = None, *,
                 free_lengths: Mapping[str, float] | None = None,
                 theta0s: Mapping[str, float] | None = None,
                 friction: str = "coupled",
                 guesses: Mapping[str, float] | None = None,
                 configurations: Mapping[str, np.ndarray] | None = None) -> None:
        op = operation if isinstance(operation, Operation) else mech.operation(operation)
        self.mech, self.op = mech, op
        self._guesses = dict(configurations or {})
        self.parts = partition(mech, op)
        theta0s = dict(theta0s or {})
        owner: dict[str, int] = {}
        for k, p in enumerate(self.parts):
            for b in p.bodies:
                owner[b] = k
        self.owner = owner
        locked = set(op.locked)
        # ---------------------------------------------- element ownership
        internal: list[list[object]] = [[] for _ in self.parts]
        self.couplings: list[_Coupling] = []
        cross_elems: list[Spring | Damper | Contact] = []
        for f in mech.forces:
            ks_ = {owner[b] for b in _element_bodies(mech, f) if b in owner}
            if len(ks_) <= 1:
                internal[next(iter(ks_)) if ks_ else 0].append(f)
            elif isinstance(f, Spring | Damper):
                cross_elems.append(f)
            else:
                raise ModelError(f"{type(f).__name__} {f.name} acts between two assemblies "
                                 f"({', '.join(self.parts[i].coordinate for i in sorted(ks_))})"
                                 "; only springs, dampers and contacts can couple assemblies",
                                 f"operation {op.name}")
        cross_elems += list(mech.contacts)
        stops: list[list[HardStop]] = [[] for _ in self.parts]
        for hs in mech.hard_stops:
            bs = {owner[b] for b in _channel_bodies(mech, hs.output) if b in owner}
            if len(bs) > 1:
                raise ModelError("a hard stop must act on a channel of one assembly",
                                 f"hard stop {hs.name}")
            if bs:
                stops[next(iter(bs))].append(hs)
        self.stops = stops
        # points each assembly must carry for the couplings
        extra: list[list[str]] = [[] for _ in self.parts]
        for f in cross_elems:
            for ref in (f.a, f.b):
                b = ref.split(".")[0]
                if b in owner:
                    extra[owner[b]].append(ref)
        # ---------------------------------------------- sub-mechanisms
        locked_bodies = tuple(b for b in mech.bodies if b.name in locked)
        self.dyn: list[Dynamics] = []
        fl0 = dict(free_lengths) if free_lengths is not None else {}
        for k, p in enumerate(self.parts):
            bodies = tuple(b for b in mech.bodies if b.name in p.bodies) + locked_bodies
            fixed_names = locked | {GROUND}
            joints = tuple(j for j in mech.joints
                           if any(b in p.bodies for b in _joint_bodies(j))
                           or all(b in fixed_names for b in _joint_bodies(j)))
            th = theta0s.get(p.coordinate, p.theta0)
            if th is None and guesses:
                th = guesses.get(p.coordinate)
            sub_op = Operation(op.name, p.coordinate, theta0=0.0 if th is None else float(th),
                               omega0=p.omega0, t_end=op.t_end, offset=p.offset,
                               locked=tuple(sorted(locked)))
            sub = Mechanism(f"{mech.name}[{p.coordinate}]", bodies, joints, ground=mech.ground,
                            forces=tuple(internal[k]), operations=(sub_op,),  # type: ignore[arg-type]
                            hard_stops=tuple(stops[k]), gravity=mech.gravity)
            if th is None:  # the drawn coordinate: the sub-mechanism once more, started there
                from toggledyn.kinematics.system import System

                s0 = System(sub, sub_op)
                th = s0.coordinate(s0.drawn_q())
                sub_op = replace(sub_op, theta0=float(th))
                sub = replace(sub, operations=(sub_op,))
            if p.more:
                self.dyn.append(self._multi(sub, sub_op, p, theta0s, tuple(extra[k])))
            else:
                self.dyn.append(Dynamics(sub, sub_op, free_lengths={},
                                         extra_points=tuple(extra[k])))
        #: assemblies, and coordinate slots: assembly k's first coordinate is slot k,
        #: its further ones (several degrees of freedom) follow every first coordinate
        self.na = len(self.parts)
        self.multi = [bool(p.more) for p in self.parts]
        self.slots: list[np.ndarray] = []
        nxt = self.na
        for k, p in enumerate(self.parts):
            self.slots.append(np.array([k, *range(nxt, nxt + len(p.more))], dtype=int))
            nxt += len(p.more)
        self.n = nxt
        self.coordinate_names = [""] * self.n
        theta0 = np.zeros(self.n)
        omega0 = np.zeros(self.n)
        for k, (p, d) in enumerate(zip(self.parts, self.dyn, strict=True)):
            for i, (slot, name) in enumerate(zip(self.slots[k], p.coordinates, strict=True)):
                self.coordinate_names[slot] = name
                theta0[slot] = (d.path.start.thetas[i] if isinstance(d, MultiDynamics)
                                else d.op.theta0)
                omega0[slot] = p.omega0 if i == 0 else p.more[i - 1][2]
        self.theta0, self.omega0 = theta0, omega0
        self.equilibrium = [p.theta0 is None and p.coordinate not in theta0s and not p.more
                            for p in self.parts]
        # fixed points (ground or locked bodies), positions in the global frame
        fixed_sys = self.dyn[0].system

        def fixed_point(ref: str) -> np.ndarray:
            bi, s = fixed_sys.local_point(ref, ref)
            if ref.split(".")[0] == GROUND:
                return s
            from toggledyn.kinematics.system import rot

            k = bi - fixed_sys.nb
            return fixed_sys.r_fixed[k] + rot(fixed_sys.phi_fixed[k]) @ s
        for f in cross_elems:
            ends, fixed = [], []
            for ref in (f.a, f.b):
                b = ref.split(".")[0]
                if b in owner:
                    k = owner[b]
                    ends.append((k, self.dyn[k].system.point_index[ref]))
                    fixed.append(None)
                else:
                    ends.append((-1, -1))
                    fixed.append(fixed_point(ref))
            chi = CONTACT_LAWS[f.law](f.restitution) if isinstance(f, Contact) else 0.0
            self.couplings.append(_Coupling(f, (ends[0], ends[1]), (fixed[0], fixed[1]),
                                            chi=chi))
        self.contacts = [c for c in self.couplings if isinstance(c.element, Contact)]
        self.v_in = np.array([c.element.rest_speed for c in self.contacts])
        # ---------------------------------------------- friction
        self.kin = [Kinetostatics(d.system) for d in self.dyn]
        self.fric = [friction != "off" and kn.has_friction for kn in self.kin]
        self.nj = [kn.nj for kn in self.kin]
        self.joint_offset = np.concatenate([[0], np.cumsum(self.nj)]).astype(int)
        self.nc = len(self.contacts)
        self.ny = 2 * self.n + 1 + self.nc + int(self.joint_offset[-1])
        self.direction = np.ones(self.n)
        self.held = [False] * self.na
        #: hard stops an assembly with several coordinates rests on (each removes one
        #: degree of freedom, by a multiplier: the stop force), by assembly
        self.resting: list[list[HardStop]] = [[] for _ in self.parts]
        #: revolute joints of such an assembly held by static friction (joint indices of
        #: its kinetostatics), each one constraint more while it sticks
        self.stuck: list[list[int]] = [[] for _ in self.parts]
        self._memo: dict[tuple, CoupledEval] = {}
        #: accepted integration steps of the last run (:func:`simulate_coupled`)
        self.integration_steps = 0
        self._held: dict[tuple[int, tuple[str, ...]], np.ndarray] = {}
        # ---------------------------------------------- free lengths and start
        self.scale = [1.0 if d.system.drive_kind == "revolute" else d.path.scale
                      for d in self.dyn]
        self._check_multi_elements()
        first = mech.operations[0] if mech.operations else op
        first_is_op = first.name == op.name
        if free_lengths is None:
            if first_is_op:
                fl0 = self._settle_free_lengths()
            else:
                fl0 = CoupledOperation(mech, first, friction="off").free_lengths
        self.set_free_lengths(fl0)
        if any(self.equilibrium) and not (free_lengths is None and first_is_op):
            self.theta0 = self._equilibrium(self.theta0)

    # ------------------------------------------------------------ set-up helpers
    def _multi(self, sub: Mechanism, sub_op: Operation, p: Part,
               theta0s: Mapping[str, float], extra: tuple[str, ...]) -> MultiDynamics:
        """The compiled assembly with several coordinates ``p.coordinates``: started at
        the given coordinates, the others from the drawn configuration (``guess``)."""
        more = tuple((m[0], m[3]) for m in p.more)
        md = MultiDynamics(sub, sub_op, more, None, free_lengths={}, extra_points=extra,
                           guess=self._guesses.get(p.coordinate))
        start = md.path.start.thetas.copy()
        given = [theta0s.get(p.coordinate, p.theta0)]
        given += [theta0s.get(m[0], m[1]) for m in p.more]
        if any(g is not None for g in given):
            for i, g in enumerate(given):
                if g is not None:
                    start[i] = float(g)
            md.path = MultiPath(md.system, start, md.path.start.q)
        return md

    def _check_multi_elements(self) -> None:
        """Hard stops of an assembly with several coordinates must act on a channel
        linear in its body coordinates when it may rest on them (checked at rest);
        the start must lie inside them (checked in the run)."""

    def state_of(self, k: int, thetas: np.ndarray) -> KinState:
        """Assembly k's kinematic state (positions) at the slot coordinates ``thetas``
        (for a several-coordinate assembly: along its first coordinate)."""
        d = self.dyn[k]
        if isinstance(d, MultiDynamics):
            return d.path.state(np.asarray(thetas)[self.slots[k]]).column(0)
        return d.path.state(float(thetas[k]))

    def set_free_lengths(self, fl: Mapping[str, float]) -> None:
        """Use these spring free lengths (m) and free angles (rad)."""
        self._memo = {}
        self.free_lengths = dict(fl)
        for d in self.dyn:
            d.free_lengths = dict(fl)
            d.forces = ForceSet(d.system, d.free_lengths)
        for c in self.couplings:
            if isinstance(c.element, Spring):
                c.free_length = self.free_lengths.get(c.element.name, 0.0)

    def _point_at(self, thetas: np.ndarray) -> Callable[[str], np.ndarray]:
        states = [self.state_of(k, thetas) for k in range(self.na)]

        def point(ref: str) -> np.ndarray:
            b = ref.split(".")[0]
            k = self.owner.get(b, 0)
            return self.dyn[k].system.point_state(ref, states[k])[0]
        return point

    def _angle_at(self, thetas: np.ndarray) -> Callable[[str], float]:
        def angle(body: str) -> float:
            if body == GROUND:
                return 0.0
            k = self.owner.get(body, 0)
            d = self.dyn[k]
            ks = self.state_of(k, thetas)
            _, phi = d.system.ext_pose(ks.q)
            return float(phi[d.system.ext_index[body]])
        return angle

    def _settle_free_lengths(self) -> dict[str, float]:
        """Free lengths from the preloads at the start, the equilibrium starts solved
        with them (a fixed point: the preload is the force in the settled state)."""
        thetas = self.theta0.copy()
        fl = free_lengths_from(self.mech, self._point_at(thetas), self._angle_at(thetas))
        if not any(self.equilibrium):
            return fl
        for _ in range(50):
            self.set_free_lengths(fl)
            thetas = self._equilibrium(thetas)
            new = free_lengths_from(self.mech, self._point_at(thetas), self._angle_at(thetas))
            change = max((abs(new[k] - fl[k]) for k in fl), default=0.0)
            fl = new
            if change < 1e-13:
                break
        self.theta0 = thetas
        return fl

    def _equilibrium(self, thetas: np.ndarray) -> np.ndarray:
        """Static equilibrium of the assemblies that start in equilibrium, the others
        held at their start."""
        idx = [k for k in range(self.na) if self.equilibrium[k]]
        if not idx:
            return thetas
        sc = np.array([self.scale[k] for k in idx])

        def resid(x: np.ndarray) -> np.ndarray:
            th = thetas.copy()
            th[idx] = x * sc
            ev = self.evaluate(th, np.zeros(self.n), friction=False)
            return np.array([ev.asm[k].fe.M * self.scale[k] for k in idx])
        sol = root(resid, thetas[idx] / sc, method="hybr", options={"xtol": 1e-14})
        r = resid(sol.x)
        ref = max(1.0, float(np.max(np.abs(resid(thetas[idx] / sc)))))
        if not np.all(np.abs(r) <= 1e-8 * ref):
            names = ", ".join(self.parts[k].coordinate for k in idx)
            raise ModelError(f"no static equilibrium found for the assemblies on {names} at the "
                             f"start (residual {np.max(np.abs(r)):.3g}); give their theta0 in "
                             "[[operations.assemblies]]", f"operation {self.op.name}")
        out = thetas.copy()
        out[idx] = sol.x * sc
        return out

    # ------------------------------------------------------------ evaluation
    def evaluate(self, thetas: np.ndarray, omegas: np.ndarray, *, friction: bool = True,
                 clamp: bool = True, states: Sequence[KinState] | None = None) -> CoupledEval:
        """Everything at one state: per-assembly kinematics, forces (internal and
        coupled), θ'' (with friction when ``friction``) and the coupling elements'
        gaps, rates, forces, potentials and dissipated powers."""
        key = None
        if states is None:
            key = self._memo_key(thetas, omegas, friction, clamp)
            hit = self._memo.get(key)
            if hit is not None:
                return hit
        ev = self._evaluate(thetas, omegas, friction, clamp, states)
        if key is not None:
            if len(self._memo) > 8:
                self._memo.clear()
            self._memo[key] = ev
        return ev

    def _memo_key(self, thetas: np.ndarray, omegas: np.ndarray, friction: bool,
                  clamp: bool) -> tuple:
        """What an evaluation depends on besides the model: the state, the options and
        the discrete mode (directions, approach speeds, resting stops, stuck joints)."""
        return (np.asarray(thetas, float).tobytes(), np.asarray(omegas, float).tobytes(),
                friction, clamp, self.direction.tobytes(), self.v_in.tobytes(),
                tuple(tuple(h.name for h in r) for r in self.resting),
                tuple(tuple(j) for j in self.stuck))

    def couplings_at(self, thetas: np.ndarray,
                     omegas: np.ndarray) -> dict[str, tuple[float, float, float, float, float]]:
        """The coupling elements' gaps (lengths), rates, forces, potentials and
        dissipated powers at a state (as :meth:`evaluate` gives them): taken from the
        evaluation already made there with friction when there is one (they do not
        depend on the joint friction), else evaluated without friction."""
        hit = self._memo.get(self._memo_key(thetas, omegas, True, True))
        if hit is not None:
            return hit.couplings
        return self.evaluate(thetas, omegas, friction=False).couplings

    def _evaluate(self, thetas: np.ndarray, omegas: np.ndarray, friction: bool, clamp: bool,
                  states: Sequence[KinState] | None) -> CoupledEval:
        mss: dict[int, MultiState] = {}
        rate = [float(omegas[k]) for k in range(self.na)]  # the rate the states scale by
        if states is not None:
            kss = list(states)
        else:
            kss = []
            for k, d in enumerate(self.dyn):
                if isinstance(d, MultiDynamics):  # h = q' (the body velocities), rate 1
                    sl = self.slots[k]
                    mss[k] = d.path.state(np.asarray(thetas, float)[sl])
                    kss.append(mss[k].moving(np.asarray(omegas, float)[sl]))
                    rate[k] = 1.0
                else:
                    kss.append(d.path.state(float(thetas[k]), clamp=clamp))
        fes = [d.forces.evaluate(kss[k], rate[k]) for k, d in enumerate(self.dyn)]
        Qx = [np.zeros(d.system.nq) for d in self.dyn]
        V = sum(fe.potential for fe in fes)
        Pd = sum(fe.power_loss for fe in fes)
        Pc = np.zeros(self.nc)
        cstates: dict[str, tuple[float, float, float, float, float]] = {}
        ci = 0
        vco: dict[int, np.ndarray] = {}  # point velocities of each assembly, m/s
        zero2 = np.zeros(2)
        for c in self.couplings:
            pos, vel = [], []
            for (k, ip), fx in zip(c.ends, c.fixed, strict=True):
                if k < 0:
                    assert fx is not None
                    pos.append(fx)
                    vel.append(zero2)
                else:
                    ks = kss[k]
                    pos.append(ks.P[ip])
                    if k not in vco:
                        vco[k] = self.dyn[k].system.point_velocity_coeff(ks.rel, ks.h) * \
                            (omegas[k] if k not in mss else 1.0)
                    vel.append(vco[k][ip])
            d = pos[1] - pos[0]
            dv = vel[1] - vel[0]
            f = c.element
            if isinstance(f, Contact):
                if f.axis is not None:
                    e = np.array(f.axis)
                    gap = float(e @ d) - f.clearance
                else:
                    L = math.hypot(d[0], d[1])
                    e = d / L if L > 0 else np.array([1.0, 0.0])
                    gap = L - f.clearance
                rate = float(e @ dv)
                pen = -gap
                F = pot = pw = 0.0
                if pen > 0:
                    kd = f.stiffness * pen ** f.exponent
                    Fel = kd
                    F = max(0.0, kd * (1.0 + c.chi * (-rate) / self.v_in[ci]))
                    pot = f.stiffness * pen ** (f.exponent + 1.0) / (f.exponent + 1.0)
                    pw = (F - Fel) * (-rate)  # ≥ 0: the part of F·δ' not stored
                    pw = max(pw, 0.0)
                V += pot
                Pc[ci] = pw
                ci += 1
                Fb = F * e  # on b, along +e (apart); on a the opposite
                cstates[f.name] = (gap, rate, F, pot, pw)
            else:
                L = math.hypot(d[0], d[1])
                e = d / L
                rate = float(e @ dv)
                if isinstance(f, Spring):
                    ften, _, pot = ForceSet.spring_force(f, None if not f.table else
                                                         _law(f), L - c.free_length)
                    V += pot
                    pw = 0.0
                else:
                    ften = f.damping * rate
                    pot, pw = 0.0, ften * rate
                    Pd += pw
                Fb = -ften * e  # tension pulls b towards a
                cstates[f.name] = (L, rate, ften, pot, pw)
            for (k, ip), sgn in zip(c.ends, (-1.0, 1.0), strict=True):
                if k < 0:
                    continue
                ks = kss[k]
                sysk = self.dyn[k].system
                bi = int(sysk._pb[ip])
                Fp = sgn * Fb
                Qx[k][3 * bi:3 * bi + 2] += Fp
                Qx[k][3 * bi + 2] += cross(ks.rel[ip], Fp)
        out: list[AsmEval] = []
        for k, d in enumerate(self.dyn):
            ks, fe = kss[k], fes[k]
            if k in mss:
                out.append(self._evaluate_multi(k, mss[k], fe, Qx[k], omegas, friction))
                continue
            if Qx[k].any():
                fe = replace(fe, Q=fe.Q + Qx[k], M=fe.M + float(ks.h @ Qx[k]))
            I, C = d.inertia_terms(ks)
            if not I > 0:
                raise SimulationError(f"assembly {self.parts[k].coordinate}: generalized "
                                      f"inertia {I:.3g} is not positive")
            om = float(omegas[k])
            st = None
            if friction and self.fric[k]:
                st = self.kin[k].solve(ks, fe, I, C, om, float(self.direction[k]))
                alpha = st.alpha
            else:
                alpha = (fe.M - C * om * om) / I
            out.append(AsmEval(ks, fe, I, C, alpha, st))
        return CoupledEval(out, cstates, V, Pd, Pc)

    def held_gradients(self, k: int, ms: MultiState) -> np.ndarray | None:
        """q-gradients (nq × p) of the stop channels assembly k rests on (their gaps'
        gradients, oriented towards the allowed side): each is linear in q."""
        if not self.resting[k]:
            return None
        key = (k, tuple(hs.name for hs in self.resting[k]))
        hit = self._held.get(key)
        if hit is None:  # constant: the channels are linear in q
            hit = self._held[key] = np.column_stack([_linear_gradient(self.dyn[k], hs)
                                                     for hs in self.resting[k]])
        return hit

    def _evaluate_multi(self, k: int, ms: MultiState, fe: ForceEval, Qx: np.ndarray,
                        omegas: np.ndarray, friction: bool) -> AsmEval:
        """An assembly with several coordinates: I θ'' = Hᵀ(Q + Q_f + C λₛ) − c, with the
        friction and the stop forces of the stops it rests on consistent (see
        :meth:`Kinetostatics.solve_n`)."""
        d = self.dyn[k]
        assert isinstance(d, MultiDynamics)
        sl = self.slots[k]
        om = np.asarray(omegas, float)[sl]
        Q = fe.Q + Qx if Qx.any() else fe.Q
        Mm = d.mass_matrix(ms)
        qv = d.accel_terms(ms, om)
        if not _positive_definite(Mm):
            raise SimulationError(f"assembly {self.parts[k].coordinate}: its mass matrix is "
                                  "not positive definite (a body without mass or inertia)")
        st, lam_s = self.kin[k].solve_n(ms, Q, Mm, qv, om, self.direction[sl],
                                        friction=friction and self.fric[k],
                                        held=self.held_gradients(k, ms),
                                        stuck=self.stuck[k])
        fe = replace(fe, Q=Q, M=ms.H.T @ Q)  # type: ignore[arg-type]
        a = AsmEval(ms.column(0), fe, Mm, ms.H.T @ (d.system.mass_diag * qv),  # type: ignore[arg-type]
                    st.alpha, st if friction and self.fric[k] else None)  # type: ignore[arg-type]
        a.ms, a.stop_forces, a.kst = ms, lam_s, st
        return a

    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        n = self.n
        ev = self.evaluate(y[:n], y[n:2 * n])
        out = np.zeros(self.ny)
        for k, a in enumerate(ev.asm):
            if self.held[k]:
                continue
            if self.multi[k]:
                sl = self.slots[k]
                out[sl] = y[n + sl]
                out[n + sl] = a.alpha
                if a.st is not None:
                    j0 = 2 * n + 1 + self.nc + int(self.joint_offset[k])
                    out[j0:j0 + self.nj[k]] = a.st.F * np.abs(a.st.rate)
                continue
            out[k] = y[n + k]
            out[n + k] = a.alpha
            if a.st is not None:
                j0 = 2 * n + 1 + self.nc + int(self.joint_offset[k])
                out[j0:j0 + self.nj[k]] = a.st.F * np.abs(a.st.rate * y[n + k])
        out[2 * n] = ev.damper_power
        out[2 * n + 1:2 * n + 1 + self.nc] = ev.contact_power
        return out


def _positive_definite(Mm: np.ndarray) -> bool:
    """Whether the symmetric matrix ``Mm`` (a mass matrix) is positive definite: its
    leading principal minors are positive (Sylvester; explicit for 2 × 2)."""
    if Mm.shape == (2, 2):
        return bool(Mm[0, 0] > 0 and Mm[0, 0] * Mm[1, 1] - Mm[0, 1] * Mm[1, 0] > 0)
    return bool(np.all(np.linalg.eigvalsh(Mm) > 0))


_LAWS: dict[tuple, object] = {}


def _law(f: Spring):  # type: ignore[no-untyped-def]
    """The piecewise-linear law of a tabulated coupling spring (cached by its table)."""
    from toggledyn.dynamics.forces import PiecewiseLinear

    key = tuple(f.table or ())
    if key not in _LAWS:
        if len(_LAWS) > 256:
            _LAWS.clear()
        _LAWS[key] = PiecewiseLinear(f.table)  # type: ignore[arg-type]
    return _LAWS[key]


# ====================================================================== integration
@dataclass
class _Cond:
    label: str
    kind: str  # impact | arm | lockup | stall | release | kink | touch | part | stop | mark
    asm: int
    fn: Callable[[np.ndarray], float]
    direction: int
    terminal: bool = True
    name: str = ""
    #: the side the condition leaves to when it starts exactly at zero (None: the
    #: condition's default rule)
    start_side: Callable[[np.ndarray], float] | None = None
    #: the condition's rounding level at a state (with ``start_side``; default
    #: :data:`RATE_NOISE`): a value within it at the start is on ``start_side``
    noise: Callable[[np.ndarray], float] | None = None


@dataclass
class _Piece:
    t0: float
    t1: float
    sol: Callable[[np.ndarray], np.ndarray] | None
    y0: np.ndarray
    direction: np.ndarray
    held: list[bool]
    v_in: np.ndarray
    e_impact: float
    resting: list[list[HardStop]] | None = None
    stuck: list[list[int]] | None = None
    #: a compiled run's piece of one instant with lagged friction: the loads it holds
    #: (a longer piece's are its dense output's, :meth:`_DenseDP5.lag_at` in
    #: :mod:`toggledyn.dynamics.trajectory`)
    lag: np.ndarray | None = None


@dataclass
class CoupledSettings:
    """Integration settings of a coupled operation (DOP853 by default)."""

    method: str = "DOP853"
    rtol: float = 1e-9
    atol: float = 1e-12
    max_step: float = math.inf
    n_out: int = 801
    max_events: int = 2000
    #: explicit output times (s) instead of ``n_out`` even samples; the start, the end
    #: and the two sides of every impact are kept as well
    t_out: tuple[float, ...] | None = None
    #: the step (s) of ``method="RK4"``, the fixed-step classical Runge–Kutta method
    #: (the compiled engine's; None: the run time / 2000)
    dt: float | None = None

    def __post_init__(self) -> None:
        from toggledyn.model.integration import check_t_out, check_tolerances, parse_times

        check_tolerances(self.rtol, self.atol, self.max_step, "coupled settings")
        if self.dt is not None and not (isinstance(self.dt, int | float)
                                        and math.isfinite(self.dt) and self.dt > 0):
            raise ModelError(f"the RK4 step dt must be a time > 0 s, got {self.dt!r}",
                             "coupled settings")
        if self.t_out is not None:
            t = (parse_times(self.t_out, "coupled settings t_out") if isinstance(self.t_out, str)
                 else check_t_out(self.t_out, "coupled settings t_out"))
            object.__setattr__(self, "t_out", t)

    @classmethod
    def of_operation(cls, op: Operation, **given: Any) -> CoupledSettings:
        """The settings of ``op``'s table (``rtol``, ``atol``, ``max_step``, ``t_out``)
        with the ``given`` ones (not None) taking precedence."""
        table = {k: getattr(op, k) for k in ("rtol", "atol", "max_step", "t_out")
                 if getattr(op, k, None) is not None}
        table.update({k: v for k, v in given.items() if v is not None})
        return cls(**table)


def simulate_coupled(mech: Mechanism, operation: Operation | str | None = None, *,
                     settings: CoupledSettings | None = None, friction: str = "coupled",
                     t_end: float | None = None, stops: Sequence[StopCondition] | None = None,
                     compiled: CoupledOperation | None = None,
                     free_lengths: Mapping[str, float] | None = None,
                     theta0s: Mapping[str, float] | None = None,
                     omega0s: Mapping[str, float] | None = None,
                     limits: Limits | None = None,
                     contact_speeds: Mapping[str, float] | None = None) -> SimulationResult:
    """Simulate one operation of a mechanism with several coupled assemblies or with
    compliant contacts (see the module docstring).  Returns a
    :class:`~toggledyn.result.SimulationResult` whose ``theta``/``omega`` are the first
    assembly's and whose channels cover every body, joint, spring and contact.
    ``limits``: the run's guards (evaluation count, wall time); ``contact_speeds``: the
    approach speeds (m/s) of contacts engaged at the start, by name (default their rest
    speeds; a run continued from another carries them over)."""
    started = time.perf_counter()
    limits = limits or Limits()
    op_given = operation if isinstance(operation, Operation) else mech.operation(operation)
    opt = settings or CoupledSettings.of_operation(op_given)
    if t_end is None and opt.t_out is not None and opt.t_out != op_given.t_out:
        t_end = opt.t_out[-1]  # output times given without an end: run to the last one
    if friction not in ("off", "coupled"):
        raise ModelError(f"an operation with contacts or several assemblies takes friction "
                         f"'coupled' or 'off', got {friction!r}")
    co = compiled or CoupledOperation(mech, operation, free_lengths=free_lengths,
                                      theta0s=theta0s, friction=friction)
    op = co.op
    tf = op.t_end if t_end is None else float(t_end)
    if not tf > 0:
        raise ModelError(f"t_end must be > 0 s, got {tf!r}", f"operation {op.name}")
    if opt.t_out is not None:
        from toggledyn.model.integration import check_t_out

        check_t_out(opt.t_out, f"operation {op.name}: t_out", tf)
    stops = op.stops if stops is None else tuple(stops)
    y0 = np.zeros(co.ny)
    y0[:co.n] = co.theta0
    y0[co.n:2 * co.n] = co.omega0
    for k, om in (omega0s or {}).items():
        y0[co.n + co.coordinate_names.index(k)] = om
    for k, d in enumerate(co.dyn):
        if isinstance(d, MultiDynamics):
            continue
        span = 0.5 * math.pi if d.system.drive_kind == "revolute" else d.path.scale
        th = float(y0[k])
        for lo, hi in ((th - span, th), (th, th + span)):
            with contextlib.suppress(LockupError):
                d.path.scan(lo, hi)
    revolute = [True] * co.n  # further coordinates are revolute joints
    for k, d in enumerate(co.dyn):
        revolute[k] = d.system.drive_kind == "revolute"
    describe = describe_coordinate(co.coordinate_names, revolute)
    for attempt in range(4):
        co.integration_steps = 0
        guard = GuardedRhs(co.rhs, where=f"operation {op.name!r}", limits=limits,
                           started=started, describe=describe)
        try:
            pieces, events, status, msg = _run(co, opt, y0, tf, stops, guard, contact_speeds)
            break
        except LockupError:
            if attempt == 3:
                raise
    res = _record(co, opt, pieces, events, status, msg, tf, friction)
    res.settings.update({"max_evaluations": limits.max_evaluations,
                         "max_wall_s": limits.max_wall_s,
                         "rhs_evaluations": guard.evaluations,
                         "rejected_trial_stages": guard.rejected_trials,
                         "integration_steps": co.integration_steps,
                         "events": len(res.events)})
    return res


def _gap_fn(co: CoupledOperation, k: int, hs: HardStop) -> Callable[[float], tuple[float, float]]:
    d = co.dyn[k]
    ch = parse_output(d.mech, hs.output, f"hard stop {hs.name}")
    sign, limit = (1.0, hs.min) if hs.min is not None else (-1.0, hs.max)
    assert limit is not None

    def gap(theta: float) -> tuple[float, float]:
        ks = d.path.state(theta, clamp=True)
        fe = d.forces.evaluate(ks, 0.0) if ch.kind == "spring" else None
        return (sign * (evaluate(ch, d.system, ks, 0.0, fe) - limit),
                sign * coefficient(ch, d.system, ks))
    return gap


def _gap_fn_n(co: CoupledOperation, k: int,
              hs: HardStop) -> Callable[[np.ndarray], tuple[float, np.ndarray]]:
    """Gap of hard stop ``hs`` on assembly k with several coordinates, and its gradient
    with respect to them (the stop acts on that combination of the coordinates)."""
    d = co.dyn[k]
    assert isinstance(d, MultiDynamics)
    ch = parse_output(d.mech, hs.output, f"hard stop {hs.name}")
    sign, limit = (1.0, hs.min) if hs.min is not None else (-1.0, hs.max)
    assert limit is not None

    def gap(thetas: np.ndarray) -> tuple[float, np.ndarray]:
        ms = d.path.state(thetas)
        ks = ms.column(0)
        fe = d.forces.evaluate(ks, 0.0) if ch.kind == "spring" else None
        grad = np.array([coefficient(ch, d.system, ms.column(i)) for i in range(d.n)])
        return sign * (evaluate(ch, d.system, ks, 0.0, fe) - limit), sign * grad
    return gap


def _run(co: CoupledOperation, opt: CoupledSettings, y0: np.ndarray, tf: float,  # type: ignore[no-untyped-def]
         stops: Sequence[StopCondition], guard: GuardedRhs,
         contact_speeds: Mapping[str, float] | None = None):
    n = co.n
    na = co.na
    gaps: dict[tuple[int, str], Any] = {
        (k, hs.name): (_gap_fn_n(co, k, hs) if co.multi[k] else _gap_fn(co, k, hs))
        for k in range(na) for hs in co.stops[k]}
    stop_of = {(k, hs.name): hs for k in range(na) for hs in co.stops[k]}

    def gval(key: tuple[int, str], yy: np.ndarray) -> float:
        """The gap of stop ``key`` at state ``yy``."""
        k = key[0]
        if co.multi[k]:
            return float(gaps[key](yy[co.slots[k]])[0])
        return gaps[key](float(yy[k]))[0]
    armed = {key: not hs.latch for key, hs in stop_of.items()}
    held_on: dict[int, tuple[str, str]] = {}  # assembly → ("stop", name) | ("friction", "")
    co.held = [False] * na
    co.resting = [[] for _ in range(na)]
    co.stuck = [[] for _ in range(na)]
    co.direction = np.ones(n)
    t, y = 0.0, y0.copy()
    # start: on a stop / latch state
    for k, name in gaps:
        g0 = gval((k, name), y)
        tol = 1e-12 * max(1.0, co.scale[k])
        if armed[(k, name)] and g0 < -tol:
            raise ModelError(f"the start lies beyond the stop (gap {g0:.3g}); start inside "
                             "the allowed range", f"hard stop {name}")
        if not armed[(k, name)] and g0 >= 0:
            armed[(k, name)] = True  # a latch already engaged at the start
    # contacts engaged at the start damp with their rest speed as approach speed
    co.v_in = np.array([c.element.rest_speed for c in co.contacts])
    for i, c in enumerate(co.contacts):
        if contact_speeds and c.element.name in contact_speeds:
            co.v_in[i] = contact_speeds[c.element.name]
    # conditions --------------------------------------------------------------
    conds: list[_Cond] = []
    for (k, name), g in gaps.items():
        if co.multi[k]:
            def gf(yy: np.ndarray, key: tuple[int, str] = (k, name)) -> float:
                return gval(key, yy)
        else:
            def gf(yy: np.ndarray, g=g, k: int = k) -> float:  # type: ignore[no-untyped-def]
                return g(float(yy[k]))[0]
        conds.append(_Cond(name, "impact", k, gf, -1, name=name))
        if stop_of[(k, name)].latch:
            conds.append(_Cond(name, "arm", k, gf, 1, name=name))
    for k, d in enumerate(co.dyn):
        if isinstance(d, MultiDynamics):
            conds += _multi_conditions(co, k, d)
            continue
        margin = 1e-7 * co.scale[k]
        for direction, lim in d.path.limits.items():
            conds.append(_Cond(f"lockup of {co.parts[k].coordinate} at {lim.theta:.6g}",
                               "lockup", k,
                               lambda yy, k=k, L=lim.theta - direction * margin: yy[k] - L,
                               direction))
        for name, ia, ib, Lk in d.forces.kink_lengths(d.free_lengths):
            def kf(yy: np.ndarray, k: int = k, ia: int = ia, ib: int = ib, Lk: float = Lk,
                   d: Dynamics = d) -> float:
                P = d.path.state(float(yy[k]), clamp=True).P
                return math.hypot(*(P[ib] - P[ia])) - Lk
            conds.append(_Cond(f"kink spring.{name}", "kink", k, kf, 0))
        if co.fric[k]:
            kin = co.kin[k]
            for jx, jf in enumerate(kin.joints):
                if jf.mu == 0 and jf.mu_static == 0:
                    continue

                def rate(yy: np.ndarray, k: int = k, jx: int = jx, kin: Kinetostatics = kin,
                         d: Dynamics = d) -> float:
                    return float(kin.rates(d.path.state(float(yy[k]), clamp=True))[jx])
                conds.append(_Cond(f"kink joint {jf.name} reverses", "kink", k, rate, 0))
                if jf.kind == "prismatic":
                    def normal(yy: np.ndarray, k: int = k, jf=jf, kin=kin) -> float:  # type: ignore[no-untyped-def]
                        st = co.evaluate(yy[:n], yy[n:2 * n]).asm[k].st
                        return float(kin.reaction(jf, st.lam)[0]) if st is not None else 1.0
                    conds.append(_Cond(f"kink joint {jf.name} normal force", "kink", k,
                                       normal, 0))
            conds.append(_Cond("stall", "stall", k, lambda yy, k=k: yy[n + k], 0))
    for c in co.couplings:
        f = c.element
        if isinstance(f, Contact):
            def cg(yy: np.ndarray, name: str = f.name) -> float:
                return co.couplings_at(yy[:n], yy[n:2 * n])[name][0]
            conds.append(_Cond(f.name, "touch", -1, cg, -1, name=f.name))
            conds.append(_Cond(f.name, "part", -1, cg, 1, name=f.name))
        elif isinstance(f, Spring) and f.mode != "both":
            Lk = c.free_length + (f.gap if f.mode == "tension" else -f.gap)

            def sk(yy: np.ndarray, name: str = f.name, Lk: float = Lk) -> float:
                return co.couplings_at(yy[:n], yy[n:2 * n])[name][0] - Lk
            conds.append(_Cond(f"kink spring.{f.name}", "kink", -1, sk, 0))
    for s in stops:
        bodies = _channel_bodies(co.mech, s.output) if s.output not in ("theta", "omega") else set()
        k = next((co.owner[b] for b in bodies if b in co.owner), 0)
        d = co.dyn[k]
        ch = parse_output(co.mech, s.output, "stop condition")

        def sf(yy: np.ndarray, ch=ch, k: int = k, d: Dynamics = d, v: float = s.value) -> float:  # type: ignore[no-untyped-def]
            if ch.kind == "theta":
                return float(yy[0]) - v
            if ch.kind == "omega":
                return float(yy[n]) - v
            if isinstance(d, MultiDynamics):
                sl = co.slots[k]
                ks = d.path.state(yy[sl]).moving(yy[n + sl])
                fe = d.forces.evaluate(ks, 1.0) if ch.kind == "spring" else None
                return evaluate(ch, d.system, ks, 1.0, fe) - v
            ks = d.path.state(float(yy[k]), clamp=True)
            fe = d.forces.evaluate(ks, float(yy[n + k])) if ch.kind == "spring" else None
            return evaluate(ch, d.system, ks, float(yy[n + k]), fe) - v
        conds.append(_Cond(s.label, "stop" if s.terminal else "mark", k, sf, s.direction,
                           s.terminal))

    def release_fn(k: int) -> Callable[[np.ndarray], float]:
        if co.multi[k] and co.held[k]:  # static friction holds it: until the drive wins
            def breaks(yy: np.ndarray) -> float:
                a = co.evaluate(yy[:n], yy[n:2 * n], friction=False).asm[k]
                assert a.ms is not None
                _, drive, cap = co.kin[k].stick_check_n(a.ms, a.fe.Q, a.I,  # type: ignore[arg-type]
                                                        co.held_gradients(k, a.ms))
                return drive - cap
            return breaks
        if co.multi[k]:  # the stop force of the last stop it came to rest on
            j = len(co.resting[k]) - 1

            def lift(yy: np.ndarray) -> float:
                a = co.evaluate(yy[:n], yy[n:2 * n]).asm[k]
                assert a.stop_forces is not None
                return -float(a.stop_forces[j])
            return lift
        kind, name = held_on[k]
        if kind == "stop":
            g = gaps[(k, name)]

            def fn(yy: np.ndarray) -> float:
                a = co.evaluate(yy[:n], yy[n:2 * n], friction=False).asm[k]
                return g(float(yy[k]))[1] * a.fe.M
            return fn

        def fr(yy: np.ndarray) -> float:
            a = co.evaluate(yy[:n], yy[n:2 * n], friction=False).asm[k]
            _, Mabs, cap = co.kin[k].stick_check(a.ks, a.fe)
            return Mabs - cap
        return fr

    events: list[Event] = []
    pieces: list[_Piece] = []
    e_impact = 0.0
    status, msg = "t_end", f"reached t_end = {tf:g} s"
    sides: dict[int, float] = {}  # condition index → side just after it fired
    h_last = 0.0
    released_now: set[int] = set()
    #: several-coordinate assemblies that left a stop at the last event: at rest there
    #: (rates below the stall rate, zero included) static friction may hold them
    left_stop: set[int] = set()
    for _ in range(opt.max_events):
        # held assemblies at zero speed; stalled assemblies with friction ---------
        for k in range(na):
            if co.multi[k]:  # friction opposes each joint's relative motion
                sl = co.slots[k]
                w = np.abs(y[n + sl])
                resting_now = w.max() < STALL_RATE and (w.max() > 0.0 or k in left_stop)
                if not co.held[k] and (k not in released_now or k in left_stop) and resting_now:
                    # it came to rest at an event (a plastic impact on its last free
                    # direction), or it left a stop at rest (the stop force fell to zero:
                    # the drive away from the stop is nil there, and static friction
                    # holds it until the drive exceeds the capacity): a stall now, as at
                    # the stall condition
                    lost = _multi_stall(co, k, t, y, events, held_on)
                    if lost is not None:
                        e_impact += lost
                nz = y[n + sl] != 0.0
                co.direction[sl[nz]] = np.sign(y[n + sl[nz]])
                continue
            if k in released_now:  # it broke away: the moment exceeds static friction
                continue
            if co.fric[k] and y[n + k] == 0.0 and not co.held[k]:
                a = co.evaluate(y[:n], y[n:2 * n], friction=False).asm[k]
                sticks, Mabs, cap = co.kin[k].stick_check(a.ks, a.fe)
                if sticks:
                    co.held[k] = True
                    held_on[k] = ("friction", "")
                    first = t == 0.0
                    kind = "stuck" if first else "stalled"
                    events.append(Event(kind, f"{kind} {co.parts[k].coordinate}", t,
                                        float(y[k]), 0.0,
                                        f"drive moment {Mabs:.6g} <= static friction "
                                        f"capacity {cap:.6g}",
                                        {"assembly": co.parts[k].coordinate,
                                         "drive_moment": Mabs, "static_capacity": cap,
                                         "deficit": cap - Mabs}))
                else:
                    co.direction[k] = math.copysign(1.0, a.fe.M)
            elif y[n + k] != 0.0:
                co.direction[k] = math.copysign(1.0, y[n + k])
        released_now = set()
        left_stop = set()
        if all(co.held):
            kinds = {held_on[k][0] for k in range(na)}
            if "friction" in kinds and held_on[0][0] == "friction":
                status = "stuck" if not pieces else "stalled"
                msg = (f"{'does not start' if not pieces else 'stalled and sticks'}: static "
                       f"friction holds {co.parts[0].coordinate} at t = {t:.6g} s")
            else:
                status = "rest"
                msg = f"every assembly at rest at t = {t:.6g} s"
            events.append(Event("rest", "rest", t, float(y[0]), 0.0, msg))
            pieces.append(_Piece(t, t, None, y.copy(), co.direction.copy(), list(co.held),
                                 co.v_in.copy(), e_impact,
                                 [list(r) for r in co.resting], [list(j) for j in co.stuck]))
            break
        active: list[_Cond] = []
        for c in conds:
            if c.asm >= 0 and co.held[c.asm] and c.kind not in ("stop", "mark"):
                continue
            if c.kind == "impact" and not armed[(c.asm, c.name)]:
                continue
            if c.kind == "impact" and any(h.name == c.name for h in co.resting[c.asm]):
                continue
            if c.kind == "kink" and c.asm >= 0 and co.multi[c.asm] and c.name and (
                    c.name in _still_joints(co, c.asm, y)):
                continue
            if c.kind == "arm" and armed[(c.asm, c.name)]:
                continue
            if c.kind == "stall" and co.held[c.asm]:
                continue
            active.append(c)
        rel = [_Cond(f"release {co.parts[k].coordinate}", "release", k, release_fn(k), 1)
               for k in range(na) if co.held[k] or co.resting[k]]
        rel += [_Cond(f"joint {co.kin[k].joints[jx].name} slips", "unstick", k,
                      _slip_fn(co, k, jx), 1, name=co.kin[k].joints[jx].name)
                for k in range(na) if not co.held[k] for jx in co.stuck[k]]
        allc = active + rel
        evfns = []
        t_start = t
        for c in allc:
            lvl = RATE_NOISE if c.noise is None else c.noise(y)
            if id(c) not in sides and c.start_side is not None and abs(c.fn(y)) <= lvl:
                sides[id(c)] = c.start_side(y)
            if id(c) not in sides and c.kind in ("stall", "touch", "part", "impact", "arm"):
                g0 = c.fn(y)
                if g0 == 0.0:  # exactly on it at the start: only a later crossing counts
                    sides[id(c)] = (float(co.direction[c.asm]) if c.kind == "stall"
                                    else -float(c.direction) or 1.0)
            side = sides.get(id(c), 0.0)

            def ev(tt: float, yy: np.ndarray, c: _Cond = c, side: float = side,
                   ts: float = t_start, seen: dict[float, float] | None = None,
                   lvl: float = lvl) -> float:
                if side and tt <= ts:
                    return side * 1e-300
                if seen is not None and tt in seen:
                    # the root search asks again at the step's ends, from the dense
                    # output: the same instant gives the same value (no false sign change)
                    return seen[tt]
                v = c.fn(yy)
                if side and c.start_side is not None and abs(v) <= lvl:
                    v = side * 1e-300  # a relative rate at rounding level: not a crossing
                if seen is not None:
                    if len(seen) > 64:
                        seen.clear()
                    seen[tt] = v
                return v
            # with several-coordinate assemblies (positions by Newton iterations) every
            # condition remembers its values; one-DOF runs are left exactly as they were
            ev.__defaults__ = (c, side, t_start, {} if co.n > co.na else None, lvl)
            ev.terminal = c.terminal  # type: ignore[attr-defined]
            ev.direction = c.direction  # type: ignore[attr-defined]
            evfns.append(ev)
        # a restart continues with the last accepted step (scipy's first-step guess can
        # overshoot far past the kinematic range right after an event)
        max_step = min(opt.max_step, 0.02 * tf)
        first = min(h_last, max_step, tf - t) if h_last else None
        sol = solve_ivp(guard, (t, tf), y, method=opt.method, rtol=opt.rtol, atol=opt.atol,
                        max_step=max_step, first_step=first, events=evfns or None,
                        dense_output=True)
        co.integration_steps += len(sol.t) - 1
        if len(sol.t) > 2:
            h_last = float(sol.t[-2] - sol.t[-3]) if len(sol.t) > 3 else float(
                sol.t[-1] - sol.t[-2])
        if sol.status == -1:
            raise guard.confirm(float(sol.t[-1]), sol.y[:, -1], sol.message)
        t1 = float(sol.t[-1])
        stopper: tuple[int, float, np.ndarray] | None = None
        for i, (c, te, ye) in enumerate(zip(allc, sol.t_events or [], sol.y_events or [],
                                            strict=False)):
            for tt, yy in zip(te, ye, strict=False):
                if c.kind == "mark" or (not c.terminal):
                    events.append(Event("mark", c.label, float(tt), float(yy[0]),
                                        float(yy[n])))
                elif abs(float(tt) - t1) <= 1e-12 * max(1.0, t1) and (
                        stopper is None or allc[stopper[0]].kind == "kink"):
                    stopper = (i, float(tt), np.asarray(yy, float))
        pieces.append(_Piece(t, t1, sol.sol, y.copy(), co.direction.copy(), list(co.held),
                             co.v_in.copy(), e_impact,
                                 [list(r) for r in co.resting], [list(j) for j in co.stuck]))
        if sol.status != 1 or stopper is None:
            t, y = t1, sol.y[:, -1].copy()
            events.append(Event("t_end", "t_end", t, float(y[0]), float(y[n])))
            break
        i, te, ye = stopper
        t, y = te, ye.copy()
        # every condition crossed at this instant fires (identical poles touch together);
        # each starts on its far side at the restart
        sides = {}
        k_prev = max(0, sol.y.shape[1] - 2)
        yprev = sol.y[:, k_prev]
        fired: list[_Cond] = []
        for cj in allc:
            if cj.kind in ("mark", "stop", "lockup", "release", "unstick") and cj is not allc[i]:
                continue
            g_prev = cj.fn(yprev)
            g_now = cj.fn(y)
            crossed = cj is allc[i] or (g_prev != 0 and (g_now * g_prev <= 0 or abs(g_now)
                                                          <= 1e-6 * abs(g_prev)))
            if not crossed:
                continue
            side = -math.copysign(1.0, g_prev) if g_prev != 0 else 1.0
            if cj is allc[i]:
                side = float(cj.direction) if cj.direction else side
            elif cj.direction and side != cj.direction:
                continue  # crossed the other way: not this condition's event
            sides[id(cj)] = side
            fired.append(cj)
        ended = next((c for c in fired if c.kind in ("stop", "lockup")), None)
        if ended is not None:
            events.append(Event(ended.kind, ended.label, t, float(y[0]), float(y[n])))
            status, msg = ended.kind, f"stopped by {ended.label} at t = {t:.6g} s"
            break
        order = {"impact": 0, "arm": 1, "release": 2, "stall": 3, "touch": 4, "part": 5}
        fired.sort(key=lambda c: order.get(c.kind, 9))
        impacted: set[int] = set()
        for c in fired:
            k = c.asm
            if c.kind == "impact" and k not in impacted and co.multi[k]:
                impacted.add(k)
                co.stuck[k] = []  # an impact breaks every joint's sticking
                hs = stop_of[(k, c.name)]
                evi = _impact_n(co, k, hs, gaps[(k, c.name)], t, y)
                sl = co.slots[k]
                if _settles_n(co, k, hs, evi, y, tf):
                    evi = _impact_n(co, k, hs, gaps[(k, c.name)], t, y, restitution=0.0)
                events.append(evi)
                e_impact += evi.data["loss_J"]
                y[n + sl] = evi.data["omega_after"]
                sides[id(c)] = 1.0
                if evi.data["restitution"] == 0.0:
                    co.resting[k].append(hs)
                    a = co.evaluate(y[:n], y[n:2 * n]).asm[k]
                    assert a.stop_forces is not None
                    if a.stop_forces[-1] > 0:  # pressed onto the stop: it holds a DOF
                        events.append(Event("rest", f"rests on {c.name}", t, float(y[k]),
                                            float(y[n + k]), f"{co.parts[k].coordinate} "
                                            "moves on along the stop (one degree of "
                                            "freedom less)",
                                            {"assembly": co.parts[k].coordinate}))
                    else:
                        co.resting[k].pop()
            elif c.kind == "release" and co.multi[k] and co.held[k]:
                co.held[k] = False
                held_on.pop(k, None)
                released_now.add(k)
                events.append(Event("release", "breaks away", t, float(y[k]), 0.0,
                                    f"{co.parts[k].coordinate} released (the drive exceeds "
                                    "static friction)", {"assembly": co.parts[k].coordinate}))
            elif c.kind == "stall" and co.multi[k]:
                if not co.held[k]:
                    lost = _multi_stall(co, k, t, y, events, held_on)
                    if lost is not None:
                        e_impact += lost
                        impacted.add(k)
            elif c.kind == "kink" and co.multi[k] and not co.held[k] and c.start_side:
                lost = _multi_stall(co, k, t, y, events, held_on)
                if lost is not None:
                    e_impact += lost
                    impacted.add(k)
                else:
                    e_impact += _try_stick(co, k, c.name, t, y, events)
            elif c.kind == "unstick" and c.name:
                jx = next(j for j, jf in enumerate(co.kin[k].joints) if jf.name == c.name)
                if jx in co.stuck[k]:
                    # the stuck constraint held the relative rate at the acceleration
                    # level: its drift is removed before the joint slips from rest
                    e_impact += _zero_relative_rate(co, k, jx, y)
                    co.stuck[k].remove(jx)
                    released_now.add(k)
                    events.append(Event("slip", f"joint {c.name} slips", t, float(y[k]),
                                        float(y[n + k]), "the friction torque it needs "
                                        "exceeds the static capacity",
                                        {"assembly": co.parts[k].coordinate}))
            elif c.kind == "release" and co.multi[k] and co.resting[k]:
                hs = co.resting[k].pop()
                released_now.add(k)
                left_stop.add(k)
                for cj in conds:
                    if cj.kind == "impact" and cj.name == hs.name:
                        sides[id(cj)] = 1.0
                events.append(Event("release", f"leaves {hs.name}", t, float(y[k]),
                                    float(y[n + k]), f"{co.parts[k].coordinate} leaves the "
                                    "stop (the degree of freedom is restored)",
                                    {"assembly": co.parts[k].coordinate}))
            elif c.kind == "impact" and k not in impacted:
                impacted.add(k)
                hs = stop_of[(k, c.name)]
                evi = _impact(co, k, hs, gaps[(k, c.name)], t, y)
                if _settles(co, k, gaps[(k, c.name)], y, evi, hs, tf):
                    evi = _impact(co, k, hs, gaps[(k, c.name)], t, y, restitution=0.0)
                events.append(evi)
                e_impact += evi.data["loss_J"]
                y[n + k] = evi.data["omega_after"]
                sides[id(c)] = 1.0
                if abs(evi.data["gap_speed_after"]) < hs.rest_speed:
                    y[n + k] = 0.0
                    a = co.evaluate(y[:n], y[n:2 * n], friction=False).asm[k]
                    if gaps[(k, c.name)](float(y[k]))[1] * a.fe.M <= 0:
                        co.held[k] = True
                        held_on[k] = ("stop", c.name)
                        events.append(Event("rest", f"rests on {c.name}", t, float(y[k]), 0.0,
                                            f"{co.parts[k].coordinate} held against the stop",
                                            {"assembly": co.parts[k].coordinate}))
            elif c.kind == "arm":
                armed[(k, c.name)] = True
                sides.pop(id(c), None)
                events.append(Event("latched", c.name, t, float(y[k]), float(y[n + k]),
                                    f"latch {c.name} engaged",
                                    {"assembly": co.parts[k].coordinate}))
                for cj in conds:  # the stop now starts on its allowed side
                    if cj.kind == "impact" and cj.name == c.name:
                        sides[id(cj)] = 1.0
            elif c.kind == "release" and co.held[k]:
                co.held[k] = False
                released_now.add(k)
                kind, name = held_on.pop(k)
                a = co.evaluate(y[:n], y[n:2 * n], friction=False).asm[k]
                co.direction[k] = math.copysign(1.0, a.fe.M) if a.fe.M != 0 else 1.0
                events.append(Event("release", f"leaves {name}" if kind == "stop"
                                    else "breaks away", t, float(y[k]), 0.0,
                                    f"{co.parts[k].coordinate} released",
                                    {"assembly": co.parts[k].coordinate}))
                if kind == "stop":
                    for cj in conds:
                        if cj.kind == "impact" and cj.name == name:
                            sides[id(cj)] = 1.0
            elif c.kind == "stall" and not co.held[k]:
                y[n + k] = 0.0
                events.append(Event("stall", f"stall {co.parts[k].coordinate}", t,
                                    float(y[k]), 0.0, "the coordinate's rate reached zero",
                                    {"assembly": co.parts[k].coordinate}))
            elif c.kind == "touch":
                ci = next(j for j, cc in enumerate(co.contacts) if cc.element.name == c.name)
                cs = co.evaluate(y[:n], y[n:2 * n], friction=False).couplings[c.name]
                co.v_in[ci] = max(abs(cs[1]), co.contacts[ci].element.rest_speed)
                events.append(Event("touch", c.name, t, float(y[0]), float(y[n]),
                                    f"contact {c.name} touches at {abs(cs[1]):.6g} m/s",
                                    {"approach_speed_m_s": abs(cs[1])}))
            elif c.kind == "part":
                events.append(Event("separation", c.name, t, float(y[0]), float(y[n]),
                                    f"contact {c.name} separates", {}))
        if impacted:
            pieces.append(_Piece(t, t, None, y.copy(), co.direction.copy(), list(co.held),
                                 co.v_in.copy(), e_impact,
                                 [list(r) for r in co.resting], [list(j) for j in co.stuck]))
    else:
        status, msg = "max_events", (f"ended after {opt.max_events} events at t = {t:.6g} s "
                                     "(a decaying oscillation)")
    events.sort(key=lambda e: e.t)
    return pieces, events, status, msg


def _multi_conditions(co: CoupledOperation, k: int, d: MultiDynamics) -> list[_Cond]:
    """Event conditions of assembly k with several coordinates: its internal springs'
    kinks and the reversal of each joint's relative motion (friction changes sign)."""
    n = co.n
    sl = co.slots[k]
    out: list[_Cond] = [_Cond("stall", "stall", k,
                              lambda yy: float(np.max(np.abs(yy[n + sl]))) - STALL_RATE, -1)]
    for name, ia, ib, Lk in d.forces.kink_lengths(d.free_lengths):
        def kf(yy: np.ndarray, ia: int = ia, ib: int = ib, Lk: float = Lk) -> float:
            P = d.path.state(yy[sl]).P
            return math.hypot(*(P[ib] - P[ia])) - Lk
        out.append(_Cond(f"kink spring.{name}", "kink", k, kf, 0))
    if co.fric[k]:
        kin = co.kin[k]
        for jx, jf in enumerate(kin.joints):
            if jf.mu == 0 and jf.mu_static == 0:
                continue

            def rate(yy: np.ndarray, jx: int = jx) -> float:
                return float(kin.rates_n(d.path.state(yy[sl]))[jx] @ yy[n + sl])

            def leaves(yy: np.ndarray, jx: int = jx) -> float:
                # the side the relative rate leaves zero to: the sign of the relative
                # acceleration without friction, the velocity terms included
                a = co.evaluate(yy[:n], yy[n:2 * n], friction=False).asm[k]
                assert a.ms is not None
                qv = d.accel_terms(a.ms, yy[n + sl])
                r = float(kin.relative_accelerations_n(a.ms, np.asarray(a.alpha), qv)[jx])
                return math.copysign(1.0, r) if r else 1.0
            def noise(yy: np.ndarray, jx: int = jx) -> float:
                R = kin.rates_n(d.path.state(yy[sl]))[jx]
                return RATE_NOISE + REL_RATE_NOISE * float(np.abs(R) @ np.abs(yy[n + sl]))
            out.append(_Cond(f"kink joint {jf.name} reverses", "kink", k, rate, 0,
                             name=jf.name, start_side=leaves, noise=noise))
    return out


#: a joint's relative rate (rad/s, m/s) at rounding level: no reversal is seen there
RATE_NOISE = 1e-14

#: a stuck joint's relative acceleration on release, as a fraction of the terms that
#: make it, below which the release does not yet move it (it stays stuck)
SLIP_NOISE = 1e-9

#: an assembly with several coordinates whose rates all fall below this (rad/s, m/s)
#: at a reversal of a joint's relative motion has stalled: its rates are set to zero
#: (the kinetic energy left, below ~1e-9 J, is booked with the impact losses)
STALL_RATE = 1e-4


def _multi_stall(co: CoupledOperation, k: int, t: float, y: np.ndarray, events: list[Event],
                 held_on: dict[int, tuple[str, str]]) -> float | None:
    """At a reversal of a joint's motion in assembly k (several coordinates): when its
    rates are all below :data:`STALL_RATE` it stalls (rates zeroed, the kinetic energy
    left booked), and static friction holds it when the drive along its tendency does
    not exceed the static capacity (:meth:`Kinetostatics.stick_check_n`).  Returns the
    kinetic energy booked (J), None when it has not stalled."""
    n = co.n
    sl = co.slots[k]
    if not np.all(np.abs(y[n + sl]) <= STALL_RATE * (1.0 + 1e-6)):
        return None
    a = co.evaluate(y[:n], y[n:2 * n], friction=False).asm[k]
    assert a.ms is not None
    w = y[n + sl].copy()
    lost = 0.5 * float(w @ a.I @ w)  # type: ignore[operator]
    y[n + sl] = 0.0
    sticks, drive, cap = False, 0.0, 0.0
    if co.fric[k]:
        a = co.evaluate(y[:n], y[n:2 * n], friction=False).asm[k]
        assert a.ms is not None
        sticks, drive, cap = co.kin[k].stick_check_n(a.ms, a.fe.Q, a.I,  # type: ignore[arg-type]
                                                     co.held_gradients(k, a.ms))
    events.append(Event("stall", f"stall {co.parts[k].coordinate}", t, float(y[k]), 0.0,
                        f"every rate below {STALL_RATE:g}; kinetic energy {lost:.3g} J "
                        "booked", {"assembly": co.parts[k].coordinate, "loss_J": lost,
                                   "drive": drive, "static_capacity": cap}))
    if sticks:
        co.held[k] = True
        held_on[k] = ("friction", "")
        events.append(Event("stalled", f"stalled {co.parts[k].coordinate}", t, float(y[k]),
                            0.0, f"drive {drive:.6g} <= static friction capacity {cap:.6g}",
                            {"assembly": co.parts[k].coordinate, "drive_moment": drive,
                             "static_capacity": cap, "deficit": cap - drive}))
    return lost


def _still_joints(co: CoupledOperation, k: int, y: np.ndarray) -> set[str]:
    """Joints of assembly k (several coordinates) that cannot move relatively at state
    ``y``: stuck by static friction, or stopped by the stops it rests on."""
    kin = co.kin[k]
    out = {kin.joints[j].name for j in co.stuck[k]}
    if co.resting[k]:
        ms = co.dyn[k].path.state(y[co.slots[k]])  # type: ignore[arg-type]
        held = co.held_gradients(k, ms)
        if co.stuck[k]:
            W = kin._unit_wrenches(ms.column(0))[:, co.stuck[k]]
            held = W if held is None else np.hstack((held, W))
        lk = kin.locked_joints(ms, held)
        out |= {jf.name for jf, f in zip(kin.joints, lk, strict=True) if f}
    return out


def _slip_fn(co: CoupledOperation, k: int, jx: int) -> Callable[[np.ndarray], float]:
    """> 0 when stuck joint jx of assembly k slips: the friction torque holding it
    exceeds its static capacity, and the motion released — the joint's kinetic
    friction opposing the way it starts to slip — moves it that way (its relative
    acceleration along it positive; with equal static and kinetic coefficients the
    capacity alone would let a joint slip that its kinetic friction stops at once).
    Returns min(|torque| − capacity, way · relative acceleration) (N·m, rad/s²)."""
    n = co.n
    d = co.dyn[k]
    kin = co.kin[k]
    sl = co.slots[k]

    def fn(yy: np.ndarray) -> float:
        a = co.evaluate(yy[:n], yy[n:2 * n]).asm[k]
        assert a.kst is not None
        assert a.stop_forces is not None
        assert a.ms is not None
        j = len(co.resting[k]) + co.stuck[k].index(jx)
        torque = float(a.stop_forces[j])
        excess = abs(torque) - float(kin.static_capacity(a.kst.lam)[jx])
        if excess < 0.0 or torque == 0.0:
            return excess
        way = -math.copysign(1.0, torque)  # the holding torque opposes the way it slips
        om = yy[n + sl]
        qv = d.accel_terms(a.ms, om)  # type: ignore[union-attr]
        st, _ = kin.solve_n(a.ms, a.fe.Q, a.I, qv, om, co.direction[sl],  # type: ignore[arg-type]
                            friction=True, held=co.held_gradients(k, a.ms),
                            stuck=[x for x in co.stuck[k] if x != jx], slip={jx: way})
        r = float(kin.relative_accelerations_n(a.ms, np.asarray(st.alpha), qv)[jx])
        # at the rounding level of the terms that make it, r has no sign yet
        R = kin.rates_n(a.ms)[jx]  # type: ignore[arg-type]
        lvl = SLIP_NOISE * float(np.abs(R) @ np.abs(np.asarray(st.alpha)) + np.max(np.abs(qv)))
        return min(excess, way * r - lvl)
    return fn


def _zero_relative_rate(co: CoupledOperation, k: int, jx: int, y: np.ndarray) -> float:
    """Set joint jx's relative rate (R θ')ⱼ of assembly k (several coordinates) to zero
    in ``y``, by the smallest change of the rates in the kinetic-energy metric that also
    keeps the stops it rests on and its other stuck joints at rest (an impulse along
    I⁻¹ Aᵀ); used where the rate is zero but for rounding or the drift of a stuck
    joint.  Returns the kinetic energy removed (J, ≥ 0, of rounding size)."""
    n = co.n
    sl = co.slots[k]
    d = co.dyn[k]
    assert isinstance(d, MultiDynamics)
    ms = d.path.state(y[sl])
    Mm = d.mass_matrix(ms)
    R = co.kin[k].rates_n(ms)
    rows = [R[jx]] + [R[j] for j in co.stuck[k] if j != jx]
    Ch = co.held_gradients(k, ms)
    A = np.vstack(rows + ([(ms.H.T @ Ch).T] if Ch is not None else []))
    w = y[n + sl].copy()
    MiAt = np.linalg.solve(Mm, A.T)
    lam = np.linalg.lstsq(A @ MiAt, A @ w, rcond=None)[0]
    w_new = w - MiAt @ lam
    y[n + sl] = w_new
    co._memo = {}
    return max(0.0, 0.5 * float(w @ Mm @ w - w_new @ Mm @ w_new))


def _try_stick(co: CoupledOperation, k: int, joint: str, t: float, y: np.ndarray,
               events: list[Event]) -> float:
    """A revolute joint of assembly k (several coordinates) whose relative motion
    reverses sticks when holding it (its relative rate zero) needs a friction torque
    within its static capacity; the assembly moves on with one degree of freedom less.
    Returns the kinetic energy of the rate's rounding removed when it sticks (J)."""
    kin = co.kin[k]
    jx = next(j for j, jf in enumerate(kin.joints) if jf.name == joint)
    if kin.joints[jx].kind != "revolute" or jx in co.stuck[k]:
        return 0.0
    co.stuck[k].append(jx)
    n = co.n
    co._memo = {}
    try:
        a = co.evaluate(y[:n], y[n:2 * n]).asm[k]
        ok = False
        if a.kst is not None and a.stop_forces is not None:
            need = abs(float(a.stop_forces[-1]))
            ok = need <= float(kin.static_capacity(a.kst.lam)[jx])
    except (np.linalg.LinAlgError, FrictionLockError):
        ok = False  # holding it would lock the assembly: it does not stick
    if not ok:
        co.stuck[k].remove(jx)
        co._memo = {}
        return 0.0
    events.append(Event("stick", f"joint {joint} sticks", t, float(y[k]), float(y[n + k]),
                        f"static friction holds joint {joint} ({need:.6g} N·m)",
                        {"assembly": co.parts[k].coordinate, "friction_torque": need}))
    return _zero_relative_rate(co, k, jx, y)


def _settles_n(co: CoupledOperation, k: int, hs: HardStop, ev: Event, y: np.ndarray,
               tf: float) -> bool:
    """:func:`_settles` for an assembly with several coordinates: the rebound's gap
    speed below the stop's rest speed, or a flight 2 v⁺/a (a the gap's acceleration
    just after the impact) shorter than 1e-6 of the run."""
    v = float(ev.data["gap_speed_after"])
    if abs(v) < hs.rest_speed:
        return True
    n = co.n
    sl = co.slots[k]
    yy = y.copy()
    yy[n + sl] = ev.data["omega_after"]
    a = co.evaluate(yy[:n], yy[n:2 * n]).asm[k]
    g = np.asarray(ev.data["gap_gradient"])
    gdot = float(g @ np.asarray(a.alpha))  # the gap's curvature term is second order here
    return gdot < 0 and 2.0 * abs(v) / -gdot < 1e-6 * tf


def _impact_n(co: CoupledOperation, k: int, hs: HardStop,
              gap: Callable[[np.ndarray], tuple[float, np.ndarray]], t: float, y: np.ndarray,
              restitution: float | None = None) -> Event:
    """Impact of assembly k with several coordinates on a stop acting on the
    combination g·θ of its coordinates (g the gap's gradient): the generalized eq. 10,
    an impulse along I⁻¹g that reverses the gap speed g·θ' by the restitution e,

        θ'₊ = θ'₋ − (1 + e) (g·θ'₋) / (gᵀ I⁻¹ g) · I⁻¹ g,

    and the loss ½ (1 − e²) (g·θ'₋)² / (gᵀ I⁻¹ g) (J).  The stops it already rests on
    keep their gap speed zero (the impulse is projected on their constraints)."""
    n = co.n
    sl = co.slots[k]
    d = co.dyn[k]
    assert isinstance(d, MultiDynamics)
    th, w_in = y[sl].copy(), y[n + sl].copy()
    _, g = gap(th)
    ms = d.path.state(th)
    Mm = d.mass_matrix(ms)
    e = hs.restitution if restitution is None else restitution
    v_in = float(g @ w_in)
    Minv = np.linalg.inv(Mm)
    Ch = co.held_gradients(k, ms)
    if Ch is not None:  # impulse free of the held directions: project I⁻¹g on them
        Gh = ms.H.T @ Ch
        P = Minv - Minv @ Gh @ np.linalg.solve(Gh.T @ Minv @ Gh, Gh.T @ Minv)
    else:
        P = Minv
    u = P @ g
    w_out = w_in - (1.0 + e) * v_in / float(g @ u) * u
    e_in = 0.5 * float(w_in @ Mm @ w_in)
    loss = e_in - 0.5 * float(w_out @ Mm @ w_out)
    data: dict[str, object] = {
        "assembly": co.parts[k].coordinate, "omega_before": w_in.tolist(),
        "omega_after": w_out.tolist(), "gap_speed_before": v_in,
        "gap_speed_after": float(g @ w_out),
        "kinetic_before_J": e_in, "loss_J": loss, "restitution": e,
        "generalized_inertia": float(1.0 / (g @ u)) if g @ u else math.inf,
        "gap_gradient": g.tolist()}
    extra, text = rayleigh_split(co.mech, hs, v_in, e_in, loss)
    data.update(extra)
    detail = f"loss {loss:.6g} J" + text
    return Event("impact", hs.name, t, float(y[0]), float(y[n]), detail, data)


def _settles(co: CoupledOperation, k: int, gap: Callable[[float], tuple[float, float]],
             y: np.ndarray, ev: Event, hs: HardStop, tf: float) -> bool:
    """Whether the rebound of assembly k ends the chattering: its speed is below the
    stop's rest speed, or the flight to the next impact (2 v⁺/a, with the acceleration
    towards the stop just after the impact) is shorter than 1e-6 of the run (the
    remaining bounces, a geometric series, would then add nothing to resolve)."""
    v = float(ev.data["gap_speed_after"])
    if abs(v) < hs.rest_speed:
        return True
    yy = y.copy()
    yy[co.n + k] = float(ev.data["omega_after"])
    a = co.evaluate(yy[:co.n], yy[co.n:2 * co.n]).asm[k]
    acc = gap(float(y[k]))[1] * a.alpha
    return acc < 0 and 2.0 * abs(v) / -acc < 1e-6 * tf


def _impact(co: CoupledOperation, k: int, hs: HardStop,
            gap: Callable[[float], tuple[float, float]], t: float, y: np.ndarray,
            restitution: float | None = None, inertia: float | None = None) -> Event:
    """Velocity jump of assembly k on a hard stop, its loss ½ Iₖ(θ'₋² − θ'₊²) and the
    Rayleigh split (eq. 9) when the stop has a wave speed; ``inertia``: Iₖ at the
    impact (kg·m² or kg) where the caller has it (default: the exact provider's)."""
    n = co.n
    theta, w_in = float(y[k]), float(y[n + k])
    _, gp = gap(theta)
    I = co.dyn[k].I(theta) if inertia is None else float(inertia)
    e = hs.restitution if restitution is None else restitution
    w_out = -e * w_in
    e_in = 0.5 * I * w_in * w_in
    loss = 0.5 * I * (w_in * w_in - w_out * w_out)
    v_in = gp * w_in
    data: dict[str, object] = {
        "assembly": co.parts[k].coordinate, "omega_before": w_in, "omega_after": w_out,
        "gap_speed_before": v_in, "gap_speed_after": gp * w_out, "kinetic_before_J": e_in,
        "loss_J": loss, "restitution": e, "generalized_inertia": I}
    extra, text = rayleigh_split(co.mech, hs, v_in, e_in, loss)
    data.update(extra)
    detail = f"loss {loss:.6g} J" + text
    return Event("impact", hs.name, t, float(y[0]), float(y[n]), detail, data)


# ====================================================================== recording
def _record_joints(chan: Callable[[str], np.ndarray], i: int, kin: Kinetostatics,
                   lam: np.ndarray, F: np.ndarray | None, energies: np.ndarray) -> None:
    """Sample ``i`` of an assembly's joint channels: each joint's reaction (N, or N and
    N·m for a prismatic joint) and its magnitude from the multipliers ``lam``, its
    friction load ``F`` (0 without friction: None) and the friction energy integral
    (J) from ``energies`` (the state's friction slots of this assembly, in joint
    order)."""
    loads = kin.normal_loads(lam)
    for jx, jf in enumerate(kin.joints):
        r = kin.reaction(jf, lam)
        if jf.kind == "revolute":
            chan(f"reaction.{jf.name}.x")[i], chan(f"reaction.{jf.name}.y")[i] = r
        else:
            chan(f"reaction.{jf.name}.normal")[i] = r[0]
            chan(f"reaction.{jf.name}.moment")[i] = r[1]
        chan(f"reaction.{jf.name}.magnitude")[i] = loads[jx]
        chan(f"friction.{jf.name}.load")[i] = F[jx] if F is not None else 0.0
        chan(f"friction.{jf.name}.energy")[i] = energies[jx]


def _record_bodies_and_elements(chan: Callable[[str], np.ndarray], i: int, sysk: Any,
                                d: Any, fe: Any, qb: np.ndarray, vb: np.ndarray,
                                ke: np.ndarray) -> None:
    """Sample ``i`` of an assembly's body channels (pose ``qb`` m/rad, velocity ``vb``
    m/s, rad/s and kinetic energy ``ke`` J per free body), its springs' lengths and
    forces, its elements' potentials and gravity's (J) — for one-DOF and several-DOF
    assemblies alike."""
    for j, b in enumerate(sysk.free):
        for c_, v in zip(("x", "y", "angle"), qb[j], strict=True):
            chan(f"body.{b.name}.{c_}")[i] = v
        for c_, v in zip(("vx", "vy", "omega"), vb[j], strict=True):
            chan(f"body.{b.name}.{c_}")[i] = v
        chan(f"body.{b.name}.kinetic")[i] = ke[j]
    for s in d.forces.spring_names:
        est = fe.elements[s]
        chan(f"spring.{s}.length")[i] = est.length
        chan(f"spring.{s}.force")[i] = est.force
    for name, est in fe.elements.items():
        chan(f"energy.element.{name}")[i] = est.potential
    chan("energy.gravity")[i] += fe.gravity_potential


def _samples(pieces: list[_Piece], events: list[Event], opt: CoupledSettings
             ) -> tuple[np.ndarray, np.ndarray, list[_Piece]]:
    """The recorded samples of a run made of ``pieces``: times (s), states (one column
    each) and the piece each belongs to — ``opt``'s output grid (``n_out`` even samples
    or ``t_out``) inside each piece, plus each piece's ends and the events' instants
    (not with ``t_out``: there only the asked-for ends), a repeated (time, state)
    dropped."""
    t_final = pieces[-1].t1
    grid = (np.asarray(opt.t_out, float) if opt.t_out is not None
            else np.linspace(0.0, t_final, max(2, opt.n_out)))
    ev_t = np.array([e.t for e in events])
    t_parts: list[np.ndarray] = []
    y_parts: list[np.ndarray] = []
    p_parts: list[np.ndarray] = []
    for j, pc in enumerate(pieces):
        if pc.sol is None:
            ts = np.array([pc.t0])
            ys = pc.y0[:, None]
        else:
            sel = grid[(grid > pc.t0) & (grid < pc.t1)]
            if opt.t_out is None:
                evs = ev_t[(ev_t > pc.t0) & (ev_t < pc.t1)]
                ts = np.unique(np.concatenate([[pc.t0, pc.t1], sel, evs]))
            else:  # the piece's ends only where asked for (or the run's start and end)
                keep = [t for t in (pc.t0, pc.t1) if t in opt.t_out or t in (0.0, t_final)]
                ts = np.unique(np.concatenate([keep, sel]))
                if not len(ts):
                    continue
            ys = pc.sol(ts)
            if ts[0] == pc.t0:
                ys[:, 0] = pc.y0
        t_parts.append(ts)
        y_parts.append(ys)
        p_parts.append(np.full(len(ts), j))
    t_all = np.concatenate(t_parts)
    y_all = np.concatenate(y_parts, axis=1)
    which = np.concatenate(p_parts)
    # a sample repeating the one before it (time and state: a piece's end and the next
    # piece's start when nothing jumped) is dropped
    same = np.r_[False, (t_all[1:] == t_all[:-1]) & np.all(y_all[:, 1:] == y_all[:, :-1], axis=0)]
    keep_ = ~same
    return t_all[keep_], y_all[:, keep_].copy(), [pieces[j] for j in which[keep_]]


def _record(co: CoupledOperation, opt: CoupledSettings, pieces: list[_Piece],
            events: list[Event], status: str, msg: str, tf: float,
            friction: str) -> SimulationResult:
    """The result of a run of ``co``: every channel at :func:`_samples`' samples by the
    exact provider (each sample's evaluation of the coupled engine)."""
    n = co.n
    ts, Y, rows_p = _samples(pieces, events, opt)
    m = len(ts)
    ch: dict[str, np.ndarray] = {}

    def chan(name: str) -> np.ndarray:
        if name not in ch:
            ch[name] = np.zeros(m)
        return ch[name]
    alpha0 = np.zeros(m)
    states: list[list[KinState]] = []  # each sample's kinematic state of every assembly
    batched = _sample_states(co, Y)
    mech = co.mech
    contact_names = [c.element.name for c in co.contacts]
    for i in range(m):
        pc = rows_p[i]
        co.direction = pc.direction.copy()
        co.v_in = pc.v_in.copy()
        co.held = list(pc.held)
        co.resting = [list(r) for r in pc.resting] if pc.resting is not None else co.resting
        co.stuck = [list(j) for j in pc.stuck] if pc.stuck is not None else co.stuck
        yy = Y[:, i]
        ev = co.evaluate(yy[:n], yy[n:2 * n], friction=friction != "off",
                         states=None if batched is None else [b[i] for b in batched])
        states.append([a.ks for a in ev.asm])
        T_total = 0.0
        for k, a in enumerate(ev.asm):
            d = co.dyn[k]
            if isinstance(d, MultiDynamics):
                T_total += _record_multi(co, k, d, a, yy, i, chan, alpha0)
                continue
            sysk = d.system
            om = 0.0 if pc.held[k] else float(yy[n + k])
            coord = co.parts[k].coordinate
            chan(f"assembly.{coord}.theta")[i] = yy[k]
            chan(f"assembly.{coord}.omega")[i] = om
            chan(f"assembly.{coord}.alpha")[i] = 0.0 if pc.held[k] else a.alpha
            chan(f"assembly.{coord}.I")[i] = a.I
            chan(f"assembly.{coord}.M")[i] = a.fe.M
            qb = a.ks.q.reshape(-1, 3)
            vb = (a.ks.h * om).reshape(-1, 3)
            ke = d.kinetic_energy(a.ks, om)
            T_total += float(np.sum(ke))
            _record_bodies_and_elements(chan, i, sysk, d, a.fe, qb, vb, ke)
            kin = co.kin[k]
            st = a.st
            if st is None and kin.nj:
                st = kin.solve(a.ks, a.fe, a.I, a.C, om, float(pc.direction[k]),
                               lagged_F=np.zeros(kin.nj),
                               alpha=0.0 if pc.held[k] else None)
            if st is not None:
                _record_joints(chan, i, kin, st.lam, st.F if a.st is not None else None,
                               yy[2 * n + 1 + co.nc + int(co.joint_offset[k]):])
                if k == 0 and sysk.fixed:
                    for bname, W in kin.latch_loads(a.ks, a.fe, st.lam).items():
                        chan(f"latch.{bname}.fx")[i], chan(f"latch.{bname}.fy")[i] = W[0], W[1]
                        chan(f"latch.{bname}.moment")[i] = W[2]
                        chan(f"latch.{bname}.magnitude")[i] = math.hypot(W[0], W[1])
                if k == 0:
                    chan("drive_reaction")[i] = st.lam[-1]
                    chan("M_friction")[i] = st.Mf
            if k == 0:
                alpha0[i] = 0.0 if pc.held[k] else a.alpha
                chan("I")[i], chan("C")[i], chan("M")[i] = a.I, a.C, a.fe.M
        for name, (gap, _rate, F, pot, _pw) in ev.couplings.items():
            f = next(c.element for c in co.couplings if c.element.name == name)
            if isinstance(f, Contact):
                chan(f"contact.{name}.gap")[i] = gap
                chan(f"contact.{name}.force")[i] = F
                chan(f"energy.element.{name}")[i] = pot
            else:
                chan(f"spring.{name}.length")[i] = gap
                chan(f"spring.{name}.force")[i] = F
                chan(f"energy.element.{name}")[i] = pot
        for ci, name in enumerate(contact_names):
            chan(f"contact.{name}.dissipated")[i] = yy[2 * n + 1 + ci]
        chan("energy.kinetic")[i] = T_total
        chan("energy.potential")[i] = ev.potential
        chan("energy.total")[i] = T_total + ev.potential
        chan("energy.dissipated")[i] = yy[2 * n]
        chan("energy.contact")[i] = float(np.sum(yy[2 * n + 1:2 * n + 1 + co.nc]))
        chan("energy.friction")[i] = float(np.sum(yy[2 * n + 1 + co.nc:]))
        chan("energy.impact")[i] = pc.e_impact
    wanted = [mech.operation(co.op.name).output] + (
        [p.travel for p in mech.breaker.poles] if mech.breaker is not None else [])
    for out in wanted:
        if out is None or out in ch:
            continue
        bodies = _channel_bodies(mech, out)
        k = next((co.owner[b] for b in bodies if b in co.owner), 0)
        d = co.dyn[k]
        chn = parse_output(mech, out)
        vals = np.empty(m)
        for i in range(m):
            if isinstance(d, MultiDynamics):
                sl = co.slots[k]
                ks = d.path.state(Y[sl, i]).moving(Y[n + sl, i])
                fe = d.forces.evaluate(ks, 1.0) if chn.kind == "spring" else None
                vals[i] = evaluate(chn, d.system, ks, 1.0, fe)
                continue
            ks = states[i][k]
            fe = d.forces.evaluate(ks, 0.0) if chn.kind == "spring" else None
            vals[i] = evaluate(chn, d.system, ks, 0.0, fe)
        ch[out] = vals
    return _result(co, opt, ts, Y, ch, alpha0, events, status, msg, tf, friction)


def _result(co: CoupledOperation, opt: CoupledSettings, ts: np.ndarray, Y: np.ndarray,
            ch: dict[str, np.ndarray], alpha0: np.ndarray, events: list[Event], status: str,
            msg: str, tf: float, friction: str) -> SimulationResult:
    """The :class:`SimulationResult` of recorded channels ``ch`` at the samples ``ts``
    (states ``Y``; ``alpha0`` the first assembly's θ''): the energy closure from the
    books' channels, the settings of a coupled run (a caller of another engine updates
    them)."""
    mech = co.mech
    E = (ch["energy.total"] + ch["energy.dissipated"] + ch["energy.friction"]
         + ch["energy.impact"] + ch["energy.contact"])
    ch["energy.closure"] = E - E[0]
    unit = "m" if isinstance(co.dyn[0].system.driver, Prismatic) else "rad"
    dofs = {p.coordinate: len(p.coordinates) for p in co.parts}
    settings: dict[str, object] = {"engine": "coupled", "provider": "exact",
                                   "integrator": "coupled-" + opt.method.lower(),
                                   "friction": friction, "rtol": opt.rtol, "atol": opt.atol,
                                   "max_step": opt.max_step, "method": opt.method,
                                   "n_out": None if opt.t_out is not None else opt.n_out,
                                   "t_out": list(opt.t_out) if opt.t_out is not None else None,
                                   "assemblies": [p.coordinate for p in co.parts],
                                   "degrees_of_freedom": dofs,
                                   "t_end_requested_s": tf}
    joints = tuple(jf.name for kin in co.kin for jf in kin.joints)
    return SimulationResult(
        t=ts, theta=Y[0].copy(), omega=ch[f"assembly.{co.parts[0].coordinate}.omega"].copy(),
        alpha=alpha0, channels=ch, events=tuple(events), success=True, message=msg,
        status=status, settings=settings, model=mech.name, operation=co.op.name,
        coordinate_unit=unit, output=mech.operation(co.op.name).output, joints=joints)


def _sample_states(co: CoupledOperation, Y: np.ndarray) -> list[list[KinState]] | None:
    """Each one-DOF assembly's kinematic state at every recorded sample (``Y``: the
    samples' states, one column each), solved in one vectorized position solve per
    assembly (:meth:`Path.states`, the same tolerances as one solve per sample); a
    coordinate at or beyond a known lock-up takes the lock-up's state, as the
    integrators' clamped evaluation does.  None for an operation with a several-DOF
    assembly (its states are solved one by one)."""
    if any(isinstance(d, MultiDynamics) for d in co.dyn):
        return None
    out: list[list[KinState]] = []
    for k, d in enumerate(co.dyn):
        path = d.path
        uniq, inv = np.unique(Y[k], return_inverse=True)
        beyond = np.zeros(len(uniq), bool)
        for direction, lim in path.limits.items():
            if lim.state is not None:
                beyond |= direction * (uniq - lim.theta) >= 0
        sts: list[KinState | None] = [None] * len(uniq)
        inside = np.flatnonzero(~beyond)
        for j, ks in zip(inside, path.states(uniq[inside]), strict=True):
            sts[j] = ks
        for j in np.flatnonzero(beyond):
            sts[j] = path.state(float(uniq[j]), clamp=True)
        out.append([sts[j] for j in inv])  # type: ignore[misc]
    return out


def _linear_gradient(d: MultiDynamics, hs: HardStop) -> np.ndarray:
    """The q-gradient of hard stop ``hs``'s gap (towards its allowed side) on assembly
    ``d``, for a channel linear in the body coordinates (a body's x, y or angle, a
    revolute joint's angle) — the row that holds the assembly on the stop."""
    s = d.system
    ch = parse_output(d.mech, hs.output, f"hard stop {hs.name}")
    linear = ch.kind == "body" or (ch.kind == "joint"
                                    and isinstance(d.mech.joint(ch.args[0]), Revolute))
    if not linear:
        raise SimulationError(f"hard stop {hs.name}: an assembly with several coordinates "
                              f"can rest only on a stop on a body's x, y or angle or a "
                              f"revolute joint's angle, not on {hs.output!r}; give the stop "
                              "a restitution so that it does not come to rest, or change "
                              "its channel")
    sign = 1.0 if hs.min is not None else -1.0
    st0 = d.path.start
    out = np.empty(s.nq)
    for j in range(s.nq):
        e = np.zeros(s.nq)
        e[j] = 1.0
        out[j] = coefficient(ch, s, KinState(0.0, st0.q, e, np.zeros(s.nq), st0.P, st0.rel,
                                             1.0))
    return sign * out


def _record_multi(co: CoupledOperation, k: int, d: MultiDynamics, a: AsmEval, yy: np.ndarray,
                  i: int, chan: Callable[[str], np.ndarray], alpha0: np.ndarray) -> float:
    """Row i of the channels of assembly k with several coordinates (every coordinate's
    θ, θ', θ'' and generalized force; bodies, springs, reactions, friction); returns
    its kinetic energy ½ θ'ᵀ I θ' (J)."""
    n = co.n
    sl = co.slots[k]
    ms = a.ms
    assert ms is not None
    assert a.kst is not None
    om = yy[n + sl]
    Mgen = np.asarray(a.fe.M)
    for j, (slot, coord) in enumerate(zip(sl, co.parts[k].coordinates, strict=True)):
        chan(f"assembly.{coord}.theta")[i] = yy[slot]
        chan(f"assembly.{coord}.omega")[i] = om[j]
        chan(f"assembly.{coord}.alpha")[i] = a.alpha[j]  # type: ignore[index]
        chan(f"assembly.{coord}.I")[i] = a.I[j, j]  # type: ignore[index]
        chan(f"assembly.{coord}.M")[i] = Mgen[j]
    for j, hs in enumerate(co.resting[k]):
        assert a.stop_forces is not None
        chan(f"stop.{hs.name}.force")[i] = a.stop_forces[j]
    sysk = d.system
    ke = d.kinetic_energy(ms, om)
    qb = ms.q.reshape(-1, 3)
    vb = (ms.H @ om).reshape(-1, 3)
    _record_bodies_and_elements(chan, i, sysk, d, a.fe, qb, vb, ke)
    kin = co.kin[k]
    st = a.kst
    _record_joints(chan, i, kin, st.lam, st.F, yy[2 * n + 1 + co.nc + int(co.joint_offset[k]):])
    if k == 0:
        alpha0[i] = a.alpha[0]  # type: ignore[index]
        chan("I")[i] = a.I[0, 0]  # type: ignore[index]
        chan("C")[i] = float(ms.H[:, 0] @ (sysk.mass_diag * ms.Hp[:, 0, 0]))
        chan("M")[i] = Mgen[0]
        chan("M_friction")[i] = float(np.asarray(st.Mf)[0])
        chan("drive_reaction")[i] = st.lam[sysk.n_constraints]
    return float(np.sum(ke))


def needs_coupled(mech: Mechanism, op: Operation) -> bool:
    """Whether ``op`` needs the coupled engine: contacts, or more than one assembly."""
    return bool(mech.contacts) or bool(op.free_coordinates) or len(partition(mech, op)) > 1
