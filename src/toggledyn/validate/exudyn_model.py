"""Convert a toggledyn :class:`~toggledyn.Mechanism` and one operation into an Exudyn model.

Exudyn (https://github.com/jgerstmayr/EXUDYN) solves the constrained equations of
motion in body coordinates,

    M q̈ + (∂g/∂q)ᵀ λ = f(q, q̇, t),        g(q) = 0,

with every body's node at its centre of gravity (x m, y m, φ rad) and one pair of
algebraic equations (and Lagrange multipliers λ) per joint.  toggledyn's own
formulation, the single generalized equation I(θ) θ'' + C(θ) θ'² = M(θ), shares
nothing with it but the model description, so agreement of the two is evidence that
the kinematic coefficients, the generalized forces and the reactions are right.

What the converter takes from toggledyn, so that both engines start identically:

* the assembled initial configuration ``dyn.path.state(theta0).q`` (and the initial
  velocities h·θ'₀), because Exudyn does not assemble a closed loop by itself;
* the resolved spring free lengths / torsion free angles ``dyn.free_lengths`` (a
  spring given by its preload has its free length computed there).

Everything else — mass matrix, constraint equations, force laws, reactions — is
Exudyn's, with these element mappings:

========================  =====================================================
toggledyn                 Exudyn
========================  =====================================================
Body                      NodeRigidBody2D (at the CG) + ObjectRigidBody2D
ground / locked body      ObjectGround (a locked body's points at its drawn pose)
Revolute(a, b)            ObjectJointRevolute2D, markers [a, b]
Prismatic(guide, slider)  ObjectJointPrismatic2D, markers [slider, guide]
Spring                    ObjectConnectorSpringDamper (a springForceUserFunction
                          for tension-/compression-only modes and tables)
Damper                    ObjectConnectorSpringDamper (damping only)
TorsionSpring / Rotary-   ObjectConnectorCoordinateSpringDamper on the two
Damper                    bodies' rotation coordinates
Force / Torque            LoadForceVector / LoadTorqueVector
gravity                   LoadMassProportional on every moving body
joint friction            LoadTorqueVector / LoadForceVector with user functions
                          (see :class:`ExudynSettings`, ``friction``)
========================  =====================================================

Reaction conventions (checked against hand-solvable cases in the tests):

* Exudyn's ``OutputVariableType.Force`` of ObjectJointRevolute2D is λ, the force that
  the body of marker 1 exerts on the body of marker 0 (global x, y), because the
  constraint is g = p₁ − p₀.  With markers [a, b] toggledyn's ``reaction.J.x|y``
  (force on body b from body a) is therefore −λ.
* ObjectJointPrismatic2D with markers [slider, guide] has g₀ = (p_guide − p_slider)·n
  (n the guide normal, fixed in the guide) and g₁ = t_slider·n: λ₀ is the normal force
  the guide exerts on the slider (along n, at the slider point) and −λ₁ the couple
  it exerts on the slider (N·m).  toggledyn's ``reaction.J.normal`` and
  ``reaction.J.moment`` are the multipliers of its own rows n·(P_s − P_g) and
  φ_s − φ_g, i.e. the normal force and couple on the slider; so normal = λ₀ and
  moment = −λ₁.

Exudyn is imported only inside functions.  All quantities are SI.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from toggledyn.errors import ModelError, SimulationError
from toggledyn.model.elements import (
    GROUND,
    Damper,
    Force,
    Mechanism,
    Operation,
    Prismatic,
    Revolute,
    RotaryDamper,
    Spring,
    Torque,
    TorsionSpring,
)

if TYPE_CHECKING:
    from toggledyn.dynamics.generalized import Dynamics, MultiDynamics

ExudynFriction = Literal["off", "implicit", "lagged"]
ExudynSolver = Literal["trapezoidal", "generalized-alpha"]


def engine_version(exu: Any) -> str:
    """The version string of an imported ``exudyn`` module."""
    v = getattr(exu, "__version__", None)
    return str(v) if v else str(exu.config.Version())


def _rot(phi: float) -> np.ndarray:
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, -s], [s, c]])


def _perp(v: np.ndarray) -> np.ndarray:
    return np.array([-v[1], v[0]])


# ---------------------------------------------------------------------------- force laws
class SpringLaw:
    """The force law of a toggledyn :class:`~toggledyn.Spring`, written here afresh (not
    imported from toggledyn) so that Exudyn's spring forces do not share its code.

    ``tension(delta)`` is the tension force (N, positive pulls the points together) at
    elongation δ = L − L₀ (m); ``potential(delta)`` the stored energy (J).
    """

    def __init__(self, spring: Spring) -> None:
        self.mode = spring.mode
        self.k = float(spring.stiffness)
        self.gap = float(spring.gap)
        self.table = None
        if spring.table:
            xs = np.array([r[0] for r in spring.table], float)
            ys = np.array([r[1] for r in spring.table], float)
            self.table = (xs, ys)

    def _law(self, x: float) -> float:
        """Force magnitude (N) at deflection x (m) of the linear law or the table."""
        if self.table is None:
            return self.k * x
        xs, ys = self.table
        if x < xs[0]:
            return float(ys[0] + (ys[1] - ys[0]) / (xs[1] - xs[0]) * (x - xs[0]))
        if x > xs[-1]:
            return float(ys[-1] + (ys[-1] - ys[-2]) / (xs[-1] - xs[-2]) * (x - xs[-1]))
        return float(np.interp(x, xs, ys))

    def _integral(self, x: float) -> float:
        """∫₀ˣ law (exact: the law is piecewise linear, so trapezoids between breaks)."""
        if self.table is None:
            return 0.5 * self.k * x * x
        lo, hi = min(0.0, x), max(0.0, x)
        xs = self.table[0]
        pts = np.unique(np.concatenate(([lo, hi], xs[(xs > lo) & (xs < hi)])))
        f = np.array([self._law(float(p)) for p in pts])
        val = float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(pts)))
        return val if x >= 0 else -val

    def tension(self, delta: float) -> float:
        """Tension (N) at elongation δ (m)."""
        if self.mode == "both":
            return self._law(delta)
        if self.mode == "tension":
            x = delta - self.gap
            return self._law(x) if x > 0 else 0.0
        x = -delta - self.gap
        return -self._law(x) if x > 0 else 0.0

    def potential(self, delta: float) -> float:
        """Stored energy (J) at elongation δ (m)."""
        if self.mode == "both":
            return self._integral(delta)
        x = (delta - self.gap) if self.mode == "tension" else (-delta - self.gap)
        return self._integral(x) if x > 0 else 0.0


# ---------------------------------------------------------------------------- settings
@dataclass(frozen=True)
class ExudynSettings:
    """Settings of the Exudyn run.

    ``step``: the fixed time step (s); the run uses the largest step ≤ ``step`` that
    divides the end time into a whole number of steps (a multiple of ``step_multiple``).
    ``solver``: ``"trapezoidal"`` — Exudyn's ``TrapezoidalIndex2`` (Newmark β = 1/4,
    γ = 1/2, constraints reduced to index 2, i.e. imposed on velocity level, which
    gives smooth Lagrange multipliers), or ``"generalized-alpha"`` (index 3 unless
    ``index2``) with ``spectral_radius``.  ``newton_rtol``/``newton_atol``: Newton
    tolerances (relative to the initial residual / absolute); ``modified_newton``:
    reuse the Jacobian between iterations.
    ``friction``: ``"off"``; ``"implicit"`` — joint friction as external torques
    (forces) from the Lagrange multipliers of the current Newton iterate (consistent
    at convergence); ``"lagged"`` — from the multipliers at the end of the previous
    step.  ``write_every``: store sensor values every n-th step.
    """

    step: float = 1e-5
    solver: ExudynSolver = "trapezoidal"
    spectral_radius: float = 0.9
    index2: bool = True
    newton_rtol: float = 1e-12
    newton_atol: float = 1e-12
    newton_max_iterations: int = 25
    modified_newton: bool = False
    friction: ExudynFriction = "off"
    write_every: int = 1
    step_multiple: int = 1

    def as_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


# ---------------------------------------------------------------------------- results
@dataclass
class ExudynResult:
    """One Exudyn run, with channels named as toggledyn's.

    ``t`` s; ``theta`` the operation's coordinate computed from Exudyn's body states
    (rad or m); ``channels``: ``body.NAME.x|y|angle|vx|vy|omega``,
    ``reaction.J.x|y`` (revolute, N, force on body b from body a, global),
    ``reaction.J.normal|moment`` (prismatic, toggledyn's convention),
    ``energy.kinetic|potential|total`` (J); ``step`` the step used (s);
    ``wall_time_s`` the solver's wall time (model build excluded).
    """

    t: np.ndarray
    theta: np.ndarray
    channels: dict[str, np.ndarray]
    step: float
    n_steps: int
    wall_time_s: float
    build_time_s: float
    settings: dict[str, Any] = field(default_factory=dict)
    engine: str = "exudyn"
    engine_version: str = ""

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "t":
            return self.t
        if name == "theta":
            return self.theta
        return self.channels[name]

    @property
    def energy_drift_rel(self) -> float:
        """max |E − E₀| / max kinetic energy (meaningful without friction or dampers)."""
        E = self.channels["energy.total"]
        T = self.channels["energy.kinetic"]
        return float(np.max(np.abs(E - E[0])) / max(float(np.max(T)), 1e-300))


@dataclass
class _Side:
    """One end of a connection: a moving body or a fixed one (ground, locked body)."""

    name: str
    free: bool
    node: int = -1
    obj: int = -1
    cg: np.ndarray = field(default_factory=lambda: np.zeros(2))  # body frame, m
    angle0: float = 0.0  # assembled (free) or drawn (locked) angle, rad
    pose: tuple[float, float, float] = (0.0, 0.0, 0.0)


# ---------------------------------------------------------------------------- the model
class ExudynModel:
    """An Exudyn model of one operation of a mechanism.

    Build it with :func:`build`; run it with :meth:`run`.  Attributes: ``mbs`` (the
    Exudyn MainSystem), ``bodies`` (name → Exudyn node/object indices), ``q0`` /
    ``v0`` (initial CG coordinates and velocities, per free body, toggledyn order).
    """

    def __init__(self, mech: Mechanism, op: Operation, dyn: Dynamics | MultiDynamics,
                 settings: ExudynSettings) -> None:
        import exudyn as exu
        from exudyn import itemInterface as ii  # noqa: N813 - Exudyn's module name

        t0 = time.perf_counter()
        self.exu = exu
        self.ii = ii
        self.mech = mech
        self.op = op
        self.settings = settings
        if settings.friction not in ("off", "implicit", "lagged"):
            raise ModelError(f"Exudyn friction must be 'off', 'implicit' or 'lagged', got "
                             f"{settings.friction!r}")
        if settings.solver not in ("trapezoidal", "generalized-alpha"):
            raise ModelError(f"Exudyn solver must be 'trapezoidal' or 'generalized-alpha', got "
                             f"{settings.solver!r}")
        self.SC = exu.SystemContainer()
        self.mbs = self.SC.AddSystem()
        mbs = self.mbs
        self.ground = mbs.AddObject(ii.ObjectGround())
        self.ground_node = mbs.AddNode(ii.NodePointGround())
        self._ground_coord = mbs.AddMarker(ii.MarkerNodeCoordinate(nodeNumber=self.ground_node,
                                                                   coordinate=0))
        from toggledyn.dynamics.generalized import MultiDynamics

        if isinstance(dyn, MultiDynamics):  # several coordinates: its start state
            st = dyn.path.start
            om = np.array([op.omega0] + [a.omega0 for a in op.free_coordinates], float)
            self.q0 = np.array(st.q, float)
            self.v0 = st.H @ om
        else:
            ks = dyn.path.state(op.theta0)
            self.q0 = np.array(ks.q, float)
            self.v0 = np.array(ks.h, float) * float(op.omega0)
        self.free_lengths = dict(dyn.free_lengths)
        locked = set(op.locked)
        self.sides: dict[str, _Side] = {GROUND: _Side(GROUND, False)}
        self.free_names: list[str] = []
        k = 0
        for b in mech.bodies:
            if b.name in locked:
                self.sides[b.name] = _Side(b.name, False, cg=np.array(b.cg, float),
                                           angle0=b.pose[2], pose=b.pose)
                continue
            q = self.q0[3 * k: 3 * k + 3]
            v = self.v0[3 * k: 3 * k + 3]
            k += 1
            node = mbs.AddNode(ii.NodeRigidBody2D(referenceCoordinates=[0.0, 0.0, 0.0],
                                                  initialCoordinates=[float(x) for x in q],
                                                  initialVelocities=[float(x) for x in v]))
            obj = mbs.AddObject(ii.ObjectRigidBody2D(mass=b.mass, inertia=b.inertia,
                                                     nodeNumber=node))
            self.sides[b.name] = _Side(b.name, True, node, obj, np.array(b.cg, float),
                                       float(q[2]), b.pose)
            self.free_names.append(b.name)
        self._markers: dict[tuple[str, str], int] = {}
        self._coord_markers: dict[str, int] = {}
        self.sensors: dict[str, tuple[int, Callable[[np.ndarray], np.ndarray]]] = {}
        self.joint_objects: dict[str, int] = {}
        self.skipped_joints: list[str] = []  # joints between two fixed bodies
        self._friction_state: dict[str, np.ndarray] = {}
        self._potentials: list[Callable[[dict[str, np.ndarray]], np.ndarray]] = []
        self._add_joints()
        self._add_forces()
        self._add_body_sensors()
        mbs.Assemble()
        self._ae_index = {name: list(mbs.systemData.GetObjectLTGAE(obj))
                          for name, obj in self.joint_objects.items()}
        self._ode2_index = {name: list(mbs.systemData.GetNodeLTGODE2(s.node))
                            for name, s in self.sides.items() if s.free}
        self._add_friction()
        self.build_time_s = time.perf_counter() - t0

    # ------------------------------------------------------------------ geometry
    def _split(self, ref: str) -> tuple[_Side, np.ndarray]:
        """The side of ``"body.point"`` and the point in that body's frame (m)."""
        body, point = ref.split(".")
        side = self.sides[body]
        if body == GROUND:
            return side, np.array(self.mech.ground[point], float)
        b = self.mech.body(body)
        p = np.array(b.cg if point == "cg" else b.points[point], float)
        return side, p

    def _fixed_global(self, side: _Side, p: np.ndarray) -> np.ndarray:
        """Global position of point p (body frame) of a fixed side (ground or locked)."""
        if side.name == GROUND:
            return p
        x, y, a = side.pose
        return np.array([x, y]) + _rot(a) @ p

    def _local(self, ref: str) -> tuple[int, list[float]]:
        """(Exudyn body, local position 3-vector) of a point reference."""
        side, p = self._split(ref)
        if side.free:
            s = p - side.cg
            return side.obj, [float(s[0]), float(s[1]), 0.0]
        g = self._fixed_global(side, p)
        return self.ground, [float(g[0]), float(g[1]), 0.0]

    def _marker(self, ref: str, kind: str) -> int:
        """A body marker of ``kind`` (``"MarkerBodyPosition"`` or ``"MarkerBodyRigid"``)
        at ``"body.point"``, created once."""
        key = (kind, ref)
        if key not in self._markers:
            body, loc = self._local(ref)
            self._markers[key] = self.mbs.AddMarker(
                getattr(self.ii, kind)(bodyNumber=body, localPosition=loc))
        return self._markers[key]

    def position_marker(self, ref: str) -> int:
        """A MarkerBodyPosition at ``"body.point"`` (created once)."""
        return self._marker(ref, "MarkerBodyPosition")

    def rigid_marker(self, ref: str) -> int:
        """A MarkerBodyRigid at ``"body.point"`` (created once)."""
        return self._marker(ref, "MarkerBodyRigid")

    def _angle_marker(self, side: _Side) -> tuple[int, float]:
        """Coordinate marker of a side's rotation and the constant angle it omits (rad)."""
        if not side.free:
            return self._ground_coord, (side.angle0 if side.name != GROUND else 0.0)
        if side.name not in self._coord_markers:
            self._coord_markers[side.name] = self.mbs.AddMarker(
                self.ii.MarkerNodeCoordinate(nodeNumber=side.node, coordinate=2))
        return self._coord_markers[side.name], 0.0

    def _body_angle0(self, side: _Side) -> float:
        return side.angle0 if side.name != GROUND else 0.0

    # ------------------------------------------------------------------ joints
    def _add_joints(self) -> None:
        ii, mbs = self.ii, self.mbs
        for j in self.mech.joints:
            if isinstance(j, Revolute):
                sa, _ = self._split(j.a)
                sb, _ = self._split(j.b)
                if not (sa.free or sb.free):
                    self.skipped_joints.append(j.name)  # between two fixed bodies: no effect
                    continue
                obj = mbs.AddObject(ii.ObjectJointRevolute2D(
                    markerNumbers=[self.position_marker(j.a), self.position_marker(j.b)]))
                self.joint_objects[j.name] = obj
                sid = mbs.AddSensor(ii.SensorObject(
                    objectNumber=obj, storeInternal=True,
                    outputVariableType=self.exu.OutputVariableType.Force))
                # Exudyn's Force = λ = force on marker-0 body (a) from marker-1 body (b)
                self.sensors[f"reaction.{j.name}.x"] = (sid, lambda d: -d[:, 1])
                self.sensors[f"reaction.{j.name}.y"] = (sid, lambda d: -d[:, 2])
            elif isinstance(j, Prismatic):
                sg, _ = self._split(j.guide)
                ss, _ = self._split(j.slider)
                if not (sg.free or ss.free):
                    self.skipped_joints.append(j.name)  # between two fixed bodies: no effect
                    continue
                u = np.array(j.axis, float) / math.hypot(*j.axis)
                U = _rot(self._body_angle0(sg)) @ u  # global axis at the start
                frame_g = sg.angle0 if sg.free else 0.0  # angle of the Exudyn marker frame
                frame_s = ss.angle0 if ss.free else 0.0
                n1 = _rot(-frame_g) @ _perp(U)
                t0 = _rot(-frame_s) @ U
                obj = mbs.AddObject(ii.ObjectJointPrismatic2D(
                    markerNumbers=[self.rigid_marker(j.slider), self.rigid_marker(j.guide)],
                    axisMarker0=[float(t0[0]), float(t0[1]), 0.0],
                    normalMarker1=[float(n1[0]), float(n1[1]), 0.0],
                    constrainRotation=True))
                self.joint_objects[j.name] = obj
                sid = mbs.AddSensor(ii.SensorUserFunction(
                    storeInternal=True, writeToFile=False,
                    sensorUserFunction=self._multiplier_sensor(j.name)))
                self.sensors[f"reaction.{j.name}.normal"] = (sid, lambda d: d[:, 1])
                self.sensors[f"reaction.{j.name}.moment"] = (sid, lambda d: -d[:, 2])
            else:  # pragma: no cover - validation rejects other types
                raise ModelError(f"unknown joint {j!r}")

    def _multiplier_sensor(self, joint: str) -> Callable[..., list[float]]:
        def uf(mbs: Any, t: float, sensorNumbers: Any, factors: Any,
               configuration: Any) -> list[float]:
            lam = mbs.systemData.GetAECoordinates(configuration)
            idx = self._ae_index[joint]
            return [float(lam[idx[0]]), float(lam[idx[1]])]
        return uf

    # ------------------------------------------------------------------ forces
    def _add_forces(self) -> None:
        ii, mbs = self.ii, self.mbs
        for f in self.mech.forces:
            if isinstance(f, Spring):
                L0 = float(self.free_lengths[f.name])
                markers = [self.position_marker(f.a), self.position_marker(f.b)]
                law = SpringLaw(f)
                if f.mode == "both" and not f.table:
                    mbs.AddObject(ii.ObjectConnectorSpringDamper(
                        markerNumbers=markers, referenceLength=L0, stiffness=f.stiffness))
                else:
                    def uf(mbs_: Any, t: float, item: int, dL: float, dL_t: float,
                           k: float, d: float, F: float, law: SpringLaw = law) -> float:
                        return law.tension(dL)
                    mbs.AddObject(ii.ObjectConnectorSpringDamper(
                        markerNumbers=markers, referenceLength=L0, stiffness=f.stiffness,
                        springForceUserFunction=uf))
                self._potentials.append(self._spring_potential(f.a, f.b, L0, law))
            elif isinstance(f, Damper):
                mbs.AddObject(ii.ObjectConnectorSpringDamper(
                    markerNumbers=[self.position_marker(f.a), self.position_marker(f.b)],
                    referenceLength=0.0, stiffness=0.0, damping=f.damping))
            elif isinstance(f, TorsionSpring | RotaryDamper):
                j = self.mech.joint(f.joint)
                sa = self.sides[j.a.split(".")[0]]
                sb = self.sides[j.b.split(".")[0]]
                if not (sa.free or sb.free):
                    continue  # acts between two fixed bodies: no effect on the motion
                ma, fa = self._angle_marker(sa)
                mb, fb = self._angle_marker(sb)
                if isinstance(f, TorsionSpring):
                    phi0 = float(self.free_lengths[f.name])
                    # Exudyn: force on marker 1's coordinate −k (q₁ − q₀ − offset); q omits
                    # a fixed body's angle, so φ_rel = q₁ − q₀ + fb − fa
                    mbs.AddObject(ii.ObjectConnectorCoordinateSpringDamper(
                        markerNumbers=[ma, mb], stiffness=f.stiffness,
                        offset=phi0 - fb + fa))
                    self._potentials.append(self._torsion_potential(sa, sb, f.stiffness, phi0))
                else:
                    mbs.AddObject(ii.ObjectConnectorCoordinateSpringDamper(
                        markerNumbers=[ma, mb], stiffness=0.0, damping=f.damping))
            elif isinstance(f, Force):
                side, _ = self._split(f.point)
                if side.free:
                    mbs.AddLoad(ii.LoadForceVector(markerNumber=self.position_marker(f.point),
                                                   loadVector=[f.fx, f.fy, 0.0]))
                self._potentials.append(self._force_potential(f))
            elif isinstance(f, Torque):
                for body, tau in ((f.body, f.torque), (f.reaction, -f.torque)):
                    if body is None or not self.sides[body].free:
                        continue
                    mbs.AddLoad(ii.LoadTorqueVector(markerNumber=self.rigid_marker(f"{body}.cg"),
                                                    loadVector=[0.0, 0.0, tau]))
                self._potentials.append(self._torque_potential(f))
            else:  # pragma: no cover
                raise ModelError(f"unknown force element {f!r}")
        g = self.mech.gravity
        if g[0] != 0.0 or g[1] != 0.0:
            for name in self.free_names:
                mm = mbs.AddMarker(ii.MarkerBodyMass(bodyNumber=self.sides[name].obj))
                mbs.AddLoad(ii.LoadMassProportional(markerNumber=mm,
                                                    loadVector=[g[0], g[1], 0.0]))
            self._potentials.append(self._gravity_potential())

    # ------------------------------------------------------------------ friction
    def _add_friction(self) -> None:
        """Joint friction as loads with user functions (Exudyn has no reaction-dependent
        pin friction).  The law is toggledyn's (see kinetostatics): revolute torque
        μ r_pin |R| + c ω_rel opposing the relative rotation; prismatic force
        μ·max(|N|, 2|M|/length) + c v_rel opposing the sliding.  No static friction: a
        joint whose relative motion stops has no friction in Exudyn."""
        if self.settings.friction == "off":
            return
        joints = [j for j in self.mech.joints if (j.mu > 0 or j.viscous > 0)
                  and j.name not in self.skipped_joints]
        if not joints:
            return
        ii, mbs = self.ii, self.mbs
        self._lag: dict[str, np.ndarray] = {j.name: np.zeros(2) for j in joints}
        if self.settings.friction == "lagged":
            def pre_step(mbs_: Any, t: float) -> bool:
                lam = mbs_.systemData.GetAECoordinates(self.exu.ConfigurationType.Current)
                for name in self._lag:
                    idx = self._ae_index[name]
                    self._lag[name] = np.array([lam[idx[0]], lam[idx[1]]])
                return True
            mbs.SetPreStepUserFunction(pre_step)
            # the start: multipliers of the initial accelerations (computed at t = 0)
        for j in joints:
            if isinstance(j, Revolute):
                sa = self.sides[j.a.split(".")[0]]
                sb = self.sides[j.b.split(".")[0]]
                for side, sign in ((sb, 1.0), (sa, -1.0)):
                    if not side.free:
                        continue
                    mbs.AddLoad(ii.LoadTorqueVector(
                        markerNumber=self.rigid_marker(f"{side.name}.cg"),
                        loadVectorUserFunction=self._revolute_friction(j, sa, sb, sign)))
            else:
                sg = self.sides[j.guide.split(".")[0]]
                ss = self.sides[j.slider.split(".")[0]]
                if ss.free:
                    mbs.AddLoad(ii.LoadForceVector(
                        markerNumber=self.position_marker(j.slider),
                        loadVectorUserFunction=self._prismatic_friction(j, sg, ss, "slider")))
                if sg.free:
                    mbs.AddLoad(ii.LoadForceVector(
                        markerNumber=self.position_marker(f"{sg.name}.cg"),
                        loadVectorUserFunction=self._prismatic_friction(j, sg, ss, "force")))
                    mbs.AddLoad(ii.LoadTorqueVector(
                        markerNumber=self.rigid_marker(f"{sg.name}.cg"),
                        loadVectorUserFunction=self._prismatic_friction(j, sg, ss, "torque")))
        mbs.Assemble()

    def _multipliers(self, mbs: Any, joint: str) -> np.ndarray:
        if self.settings.friction == "lagged":
            return self._lag[joint]
        lam = mbs.systemData.GetAECoordinates(self.exu.ConfigurationType.Current)
        idx = self._ae_index[joint]
        return np.array([lam[idx[0]], lam[idx[1]]])

    def _state(self, mbs: Any, side: _Side) -> tuple[np.ndarray, np.ndarray]:
        """(x, y, φ) and their rates of a side at the current iterate (fixed: constant)."""
        if not side.free:
            if side.name == GROUND:
                return np.zeros(3), np.zeros(3)
            cg = self._fixed_global(side, side.cg)
            return np.array([cg[0], cg[1], side.angle0]), np.zeros(3)
        cfg = self.exu.ConfigurationType.Current
        idx = self._ode2_index[side.name]
        q = mbs.systemData.GetODE2Coordinates(cfg)
        v = mbs.systemData.GetODE2Coordinates_t(cfg)
        return np.array([q[i] for i in idx]), np.array([v[i] for i in idx])

    def _revolute_friction(self, j: Revolute, sa: _Side, sb: _Side,
                           sign: float) -> Callable[..., list[float]]:
        k = j.mu * j.pin_radius

        def uf(mbs: Any, t: float, load: Any) -> list[float]:
            lam = self._multipliers(mbs, j.name)
            w = self._state(mbs, sb)[1][2] - self._state(mbs, sa)[1][2]
            tau_b = -math.copysign(1.0, w) * k * math.hypot(lam[0], lam[1]) if w != 0 else 0.0
            tau_b -= j.viscous * w
            return [0.0, 0.0, sign * tau_b]
        return uf

    def _prismatic_friction(self, j: Prismatic, sg: _Side, ss: _Side,
                            part: str) -> Callable[..., list[float]]:
        u = np.array(j.axis, float) / math.hypot(*j.axis)
        _, s_loc = self._split(j.slider)
        s_rel = s_loc - ss.cg  # slider point from the slider's CG, slider frame

        def uf(mbs: Any, t: float, load: Any) -> list[float]:
            lam = self._multipliers(mbs, j.name)
            N, Mz = abs(lam[0]), abs(lam[1])
            normal = max(N, 2.0 * Mz / j.length) if j.length > 0 else N
            (qg, vg), (qs, vs) = self._state(mbs, sg), self._state(mbs, ss)
            if ss.free:
                rs = _rot(qs[2]) @ s_rel
                Ps = qs[:2] + rs
                vPs = vs[:2] + vs[2] * _perp(rs)
            else:
                Ps = self._fixed_global(ss, s_loc)
                vPs = np.zeros(2)
            ang_g = qg[2] if sg.name != GROUND else 0.0
            U = _rot(ang_g) @ u
            vG = vg[:2] + vg[2] * _perp(Ps - qg[:2])
            vrel = float(U @ (vPs - vG))
            mag = (-math.copysign(1.0, vrel) * j.mu * normal if vrel != 0 else 0.0)
            mag -= j.viscous * vrel
            F = mag * U  # on the slider
            if part == "slider":
                return [float(F[0]), float(F[1]), 0.0]
            if part == "force":
                return [float(-F[0]), float(-F[1]), 0.0]
            d = Ps - qg[:2]
            return [0.0, 0.0, float(-(d[0] * F[1] - d[1] * F[0]))]
        return uf

    # ------------------------------------------------------------------ sensors
    def _add_body_sensors(self) -> None:
        ii, mbs, ovt = self.ii, self.mbs, self.exu.OutputVariableType
        for name in self.free_names:
            node = self.sides[name].node
            sq = mbs.AddSensor(ii.SensorNode(nodeNumber=node, storeInternal=True,
                                             outputVariableType=ovt.Coordinates))
            sv = mbs.AddSensor(ii.SensorNode(nodeNumber=node, storeInternal=True,
                                             outputVariableType=ovt.Coordinates_t))
            for k, c in enumerate(("x", "y", "angle")):
                self.sensors[f"body.{name}.{c}"] = (sq, lambda d, k=k: d[:, 1 + k])
            for k, c in enumerate(("vx", "vy", "omega")):
                self.sensors[f"body.{name}.{c}"] = (sv, lambda d, k=k: d[:, 1 + k])

    # ------------------------------------------------------------------ energy
    def _point_series(self, ch: dict[str, np.ndarray], ref: str) -> np.ndarray:
        """Global position (n, 2) of a point along the stored motion."""
        side, p = self._split(ref)
        n = len(ch["t"])
        if not side.free:
            return np.tile(self._fixed_global(side, p), (n, 1))
        s = p - side.cg
        x, y, a = (ch[f"body.{side.name}.{c}"] for c in ("x", "y", "angle"))
        c, sn = np.cos(a), np.sin(a)
        return np.column_stack([x + c * s[0] - sn * s[1], y + sn * s[0] + c * s[1]])

    def _angle_series(self, ch: dict[str, np.ndarray], side: _Side) -> np.ndarray:
        if side.free:
            return ch[f"body.{side.name}.angle"]
        return np.full(len(ch["t"]), self._body_angle0(side))

    def _spring_potential(self, a: str, b: str, L0: float,
                          law: SpringLaw) -> Callable[[dict[str, np.ndarray]], np.ndarray]:
        def pot(ch: dict[str, np.ndarray]) -> np.ndarray:
            L = np.linalg.norm(self._point_series(ch, b) - self._point_series(ch, a), axis=1)
            return np.array([law.potential(float(v - L0)) for v in L])
        return pot

    def _torsion_potential(self, sa: _Side, sb: _Side, k: float,
                           phi0: float) -> Callable[[dict[str, np.ndarray]], np.ndarray]:
        def pot(ch: dict[str, np.ndarray]) -> np.ndarray:
            rel = self._angle_series(ch, sb) - self._angle_series(ch, sa)
            return 0.5 * k * (rel - phi0) ** 2
        return pot

    def _force_potential(self, f: Force) -> Callable[[dict[str, np.ndarray]], np.ndarray]:
        def pot(ch: dict[str, np.ndarray]) -> np.ndarray:
            P = self._point_series(ch, f.point)
            return -(f.fx * P[:, 0] + f.fy * P[:, 1])
        return pot

    def _torque_potential(self, f: Torque) -> Callable[[dict[str, np.ndarray]], np.ndarray]:
        def pot(ch: dict[str, np.ndarray]) -> np.ndarray:
            V = -f.torque * self._angle_series(ch, self.sides[f.body])
            if f.reaction:
                V = V + f.torque * self._angle_series(ch, self.sides[f.reaction])
            return V
        return pot

    def _gravity_potential(self) -> Callable[[dict[str, np.ndarray]], np.ndarray]:
        gx, gy = self.mech.gravity

        def pot(ch: dict[str, np.ndarray]) -> np.ndarray:
            V = np.zeros(len(ch["t"]))
            for name in self.free_names:
                m = self.mech.body(name).mass
                V -= m * (gx * ch[f"body.{name}.x"] + gy * ch[f"body.{name}.y"])
            return V
        return pot

    # ------------------------------------------------------------------ running
    def theta_series(self, ch: dict[str, np.ndarray]) -> np.ndarray:
        """The operation's coordinate θ (rad or m) from Exudyn's body states."""
        j = self.mech.joint(self.op.coordinate)
        if isinstance(j, Revolute):
            sa = self.sides[j.a.split(".")[0]]
            sb = self.sides[j.b.split(".")[0]]
            return self._angle_series(ch, sb) - self._angle_series(ch, sa) + self.op.offset
        sg = self.sides[j.guide.split(".")[0]]
        u = np.array(j.axis, float) / math.hypot(*j.axis)
        ag = self._angle_series(ch, sg)
        U = np.column_stack([np.cos(ag) * u[0] - np.sin(ag) * u[1],
                             np.sin(ag) * u[0] + np.cos(ag) * u[1]])
        d = self._point_series(ch, j.slider) - self._point_series(ch, j.guide)
        return np.sum(U * d, axis=1) + self.op.offset

    def _velocity_series(self, ch: dict[str, np.ndarray], side: _Side
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """CG position (n, 2), CG velocity (n, 2) and angular velocity (n,) of a side."""
        n = len(ch["t"])
        if not side.free:
            cg = self._fixed_global(side, side.cg) if side.name != GROUND else np.zeros(2)
            return np.tile(cg, (n, 1)), np.zeros((n, 2)), np.zeros(n)
        b = side.name
        return (np.column_stack([ch[f"body.{b}.x"], ch[f"body.{b}.y"]]),
                np.column_stack([ch[f"body.{b}.vx"], ch[f"body.{b}.vy"]]),
                ch[f"body.{b}.omega"])

    def joint_rate_series(self, ch: dict[str, np.ndarray], j: Revolute | Prismatic
                          ) -> np.ndarray:
        """Relative rotation rate ω_b − ω_a (rad/s) of a revolute joint, or sliding speed
        (m/s) of a prismatic joint along its axis, from Exudyn's body states."""
        if isinstance(j, Revolute):
            wa = self._velocity_series(ch, self.sides[j.a.split(".")[0]])[2]
            wb = self._velocity_series(ch, self.sides[j.b.split(".")[0]])[2]
            return wb - wa
        sg = self.sides[j.guide.split(".")[0]]
        ss = self.sides[j.slider.split(".")[0]]
        rs, vs, ws = self._velocity_series(ch, ss)
        rg, vg, wg = self._velocity_series(ch, sg)
        Ps = self._point_series(ch, j.slider)
        vPs = vs + ws[:, None] * np.column_stack([-(Ps - rs)[:, 1], (Ps - rs)[:, 0]])
        vG = vg + wg[:, None] * np.column_stack([-(Ps - rg)[:, 1], (Ps - rg)[:, 0]])
        u = np.array(j.axis, float) / math.hypot(*j.axis)
        ag = self._angle_series(ch, sg)
        U = np.column_stack([np.cos(ag) * u[0] - np.sin(ag) * u[1],
                             np.sin(ag) * u[0] + np.cos(ag) * u[1]])
        return np.sum(U * (vPs - vG), axis=1)

    def run(self, t_end: float) -> ExudynResult:
        """Integrate from the assembled start to ``t_end`` (s) with a fixed step."""
        exu = self.exu
        st = self.settings
        if not (t_end > 0 and math.isfinite(t_end)):
            raise ModelError(f"t_end must be > 0 s, got {t_end!r}")
        if not st.step > 0:
            raise ModelError(f"the Exudyn step must be > 0 s, got {st.step!r}")
        m = max(1, int(st.step_multiple))
        n = m * max(1, math.ceil(t_end / (st.step * m) - 1e-9))
        h = t_end / n
        ss = exu.SimulationSettings()
        ti = ss.timeIntegration
        ti.numberOfSteps = n
        ti.endTime = t_end
        ti.verboseMode = 0
        ti.newton.relativeTolerance = st.newton_rtol
        ti.newton.absoluteTolerance = st.newton_atol
        ti.newton.maxIterations = st.newton_max_iterations
        ti.newton.useModifiedNewton = st.modified_newton
        ga = ti.generalizedAlpha
        ga.computeInitialAccelerations = True
        if st.solver == "generalized-alpha":
            ga.spectralRadius = st.spectral_radius
            ga.useIndex2Constraints = st.index2
            ga.useNewmark = False
            solver = exu.DynamicSolverType.GeneralizedAlpha
        else:
            solver = exu.DynamicSolverType.TrapezoidalIndex2
        ss.solution.file.write = False
        ss.solution.sensors.active = True
        ss.solution.sensors.writePeriod = h * st.write_every * (1.0 - 1e-9)
        ss.show.computationTime = False
        ss.show.statistics = False
        t0 = time.perf_counter()
        ok = self.mbs.SolveDynamic(ss, solverType=solver)
        wall = time.perf_counter() - t0
        if not ok:
            raise SimulationError(f"Exudyn's solver failed for operation {self.op.name!r} "
                                  f"(step {h:.3g} s)")
        data: dict[int, np.ndarray] = {}
        ch: dict[str, np.ndarray] = {}
        for name, (sid, fn) in self.sensors.items():
            if sid not in data:
                data[sid] = np.asarray(self.mbs.GetSensorStoredData(sid), float)
            ch[name] = np.asarray(fn(data[sid]), float)
        t = data[next(iter(data))][:, 0].copy()
        ch["t"] = t
        T = np.zeros(len(t))
        for name in self.free_names:
            b = self.mech.body(name)
            vx, vy, om = (ch[f"body.{name}.{c}"] for c in ("vx", "vy", "omega"))
            T += 0.5 * b.mass * (vx**2 + vy**2) + 0.5 * b.inertia * om**2
        V = np.zeros(len(t))
        for pot in self._potentials:
            V = V + pot(ch)
        ch["energy.kinetic"] = T
        ch["energy.potential"] = V
        ch["energy.total"] = T + V
        for j in self.mech.joints:
            if j.name not in self.skipped_joints:
                ch[f"joint.{j.name}.rate"] = self.joint_rate_series(ch, j)
        theta = self.theta_series(ch)
        del ch["t"]
        return ExudynResult(t=t, theta=theta, channels=ch, step=h, n_steps=n, wall_time_s=wall,
                            build_time_s=self.build_time_s,
                            settings={**st.as_dict(), "step_used": h, "n_steps": n},
                            engine_version=engine_version(exu))


def build(mech: Mechanism, operation: Operation | str | None = None, *,
          settings: ExudynSettings | None = None,
          dynamics: Dynamics | MultiDynamics | None = None) -> ExudynModel:
    """An Exudyn model of ``operation`` of ``mech`` (default: its first operation).

    ``dynamics``: a prepared :class:`toggledyn.Dynamics` for the same operation (its
    assembled start and resolved free lengths are used), or a
    :class:`~toggledyn.dynamics.generalized.MultiDynamics` of an assembly with several
    coordinates (its start configuration, the rates θ'₀ of the operation and of its
    ``free_coordinates`` — a free latch); made here when None.
    Raises :class:`ModelError` when Exudyn is not installed.
    """
    try:
        import exudyn  # noqa: F401
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ModelError("the validation needs Exudyn: pip install 'toggledyn[validate]' "
                         f"({exc})") from None
    from toggledyn.dynamics.generalized import Dynamics

    dyn = dynamics if dynamics is not None else Dynamics(mech, operation)
    op = operation if isinstance(operation, Operation) else dyn.op  # its free coordinates
    return ExudynModel(mech, op, dyn, settings or ExudynSettings())


def run(mech: Mechanism, operation: Operation | str | None = None, *, t_end: float,
        settings: ExudynSettings | None = None, dynamics: Dynamics | None = None
        ) -> ExudynResult:
    """Build an Exudyn model of the operation and integrate it to ``t_end`` (s)."""
    return build(mech, operation, settings=settings, dynamics=dynamics).run(t_end)
