"""Generalized inertia, damping and moment of a one-degree-of-freedom operation.

The paper's equation of motion (its eq. 1) is  I(θ) θ'' + C(θ) θ'² = M(θ, θ') with

* I(θ) = Σ mᵢ (h_gix² + h_giy²) + Iᵢ hᵢ²                    (eq. 2), kg·m² (or kg)
* C(θ) = Σ mᵢ (h_gix h'_gix + h_giy h'_giy) + Iᵢ hᵢ h'ᵢ = ½ dI/dθ   (eq. 3)
* M(θ, θ') = h · Q, the virtual work of every force element per unit δθ.

Here h is the vector of first-order kinematic coefficients of every body's CG and angle
(h_gix, h_giy, hᵢ in the paper's notation) and h' the second-order ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from toggledyn.dynamics.forces import ForceEval, ForceSet, resolve_free_lengths
from toggledyn.errors import SimulationError
from toggledyn.kinematics.multipath import MultiState
from toggledyn.kinematics.path import Path
from toggledyn.kinematics.system import KinState, System
from toggledyn.model.elements import Mechanism, Operation


@dataclass(frozen=True)
class Generalized:
    """Generalized quantities at one state.

    ``I`` kg·m² (kg for a prismatic coordinate), ``C`` = ½ dI/dθ, ``M`` N·m (N);
    ``alpha`` = θ'' = (M − C θ'²)/I; ``ks`` the kinematic state; ``forces`` the force
    evaluation (potential J, damper power W, per-element states).
    """

    theta: float
    omega: float
    I: float
    C: float
    M: float
    alpha: float
    ks: KinState
    forces: ForceEval


class Dynamics:
    """A mechanism compiled for one operation: its path, force elements and equation
    of motion.

    Parameters
    ----------
    mech: the mechanism description.
    operation: an :class:`Operation`, an operation name, or None for the first one.
    free_lengths: resolved spring free lengths / free angles; by default computed from
        the springs' free lengths or preloads at the start of the model's first
        operation.
    theta0: assemble at this coordinate instead of the operation's ``theta0``.
    extra_points: further points ``"body.point"`` to carry in every kinematic state
        (those of coupling elements evaluated by :mod:`toggledyn.dynamics.coupled`).
    """

    def __init__(self, mech: Mechanism, operation: Operation | str | None = None, *,
                 free_lengths: dict[str, float] | None = None,
                 theta0: float | None = None, guess: np.ndarray | None = None,
                 extra_points: tuple[str, ...] = ()) -> None:
        op = operation if isinstance(operation, Operation) else mech.operation(operation)
        self.mech = mech
        self.op = op
        self.system = System(mech, op)
        ForceSet(self.system, {})  # registers the force elements' points
        for ref in extra_points:  # points of elements evaluated outside (couplings)
            self.system.add_point(ref, ref)
        self.system.sealed = True
        self.theta0 = op.theta0 if theta0 is None else float(theta0)
        self.path = Path(self.system, self.theta0, guess=guess)
        if free_lengths is None:
            first = mech.operations[0] if mech.operations else op
            if first is op or first.name == op.name:
                ref_state = self.path.state(op.theta0)
                free_lengths = resolve_free_lengths(mech, ref_state, self.system)
            else:
                ref = Dynamics(mech, first, free_lengths={})
                free_lengths = resolve_free_lengths(
                    mech, ref.path.state(first.theta0), ref.system)
        self.free_lengths = dict(free_lengths)
        self.forces = ForceSet(self.system, self.free_lengths)

    # ------------------------------------------------------------- quantities
    def inertia_terms(self, ks: KinState) -> tuple[float, float]:
        """(I, C) at kinematic state ``ks`` — eqs. 2 and 3."""
        m = self.system.mass_diag
        return float(np.dot(m, ks.h * ks.h)), float(np.dot(m, ks.h * ks.hp))

    def at(self, theta: float, omega: float = 0.0, clamp: bool = False) -> Generalized:
        """All generalized quantities at θ (rad or m) and θ' (rad/s or m/s).

        ``clamp``: beyond a known lock-up use the configuration at the lock-up (see
        :meth:`Path.state`)."""
        return self.at_state(self.path.state(theta, clamp=clamp), omega)

    def at_state(self, ks: KinState, omega: float = 0.0) -> Generalized:
        """:meth:`at` for an already solved kinematic state."""
        theta = ks.theta
        I, C = self.inertia_terms(ks)
        fe = self.forces.evaluate(ks, omega)
        if not I > 0:
            raise SimulationError(
                f"operation {self.op.name!r}: generalized inertia I = {I:.3g} at θ = {theta:.6g}"
                " is not positive; every moving body needs mass, and a body that only "
                "rotates needs a centroidal inertia > 0")
        alpha = (fe.M - C * omega * omega) / I
        return Generalized(theta, omega, I, C, fe.M, alpha, ks, fe)

    def I(self, theta: float) -> float:  # noqa: E743 - the paper's symbol
        """Generalized inertia I(θ), eq. 2."""
        return self.inertia_terms(self.path.state(theta))[0]

    def C(self, theta: float) -> float:
        """Generalized damping C(θ) = ½ dI/dθ, eq. 3."""
        return self.inertia_terms(self.path.state(theta))[1]

    def M(self, theta: float, omega: float = 0.0) -> float:
        """Generalized moment M(θ, θ') by virtual work of every force element."""
        return self.forces.evaluate(self.path.state(theta), omega).M

    def kinetic_energy(self, ks: KinState, omega: float) -> np.ndarray:
        """Kinetic energy of every free body (J), eq. 6: ½ m v² + ½ I ω²."""
        m = self.system.mass_diag.reshape(-1, 3)
        hb = ks.h.reshape(-1, 3)
        return 0.5 * omega * omega * np.sum(m * hb * hb, axis=1)

    def grid(self, thetas: np.ndarray, omega: float = 0.0) -> dict[str, np.ndarray]:
        """A table of the operation over a grid of θ values (the kinematics solved for
        the whole grid at once, :meth:`Path.states`).

        Returns arrays (first axis θ): ``theta``; ``I``, ``C``, ``M`` (at θ' = ``omega``)
        and the potential energy ``V`` (J); ``q``, ``h``, ``hp`` — the coordinates and
        their first and second kinematic coefficients, shape (n, nq), the per-design
        table that later evaluations can interpolate.
        """
        thetas = np.asarray(thetas, float)
        states = self.path.states(thetas)
        n = len(thetas)
        out = {k: np.empty(n) for k in ("theta", "I", "C", "M", "V")}
        out["theta"][:] = thetas
        out["q"] = np.array([ks.q for ks in states])
        out["h"] = np.array([ks.h for ks in states])
        out["hp"] = np.array([ks.hp for ks in states])
        m = self.system.mass_diag
        out["I"][:] = np.sum(m * out["h"] ** 2, axis=1)
        out["C"][:] = np.sum(m * out["h"] * out["hp"], axis=1)
        for k, ks in enumerate(states):
            fe = self.forces.evaluate(ks, omega)
            out["M"][k] = fe.M
            out["V"][k] = fe.potential
        return out


class MultiDynamics:
    """An assembly with n independent coordinates (the operation's coordinate, then
    ``coordinates``, further revolute joints with their offsets): the equation of motion

        I(θ) θ'' + c(θ, θ') = M(θ, θ')

    with the mass matrix I = Hᵀ m H (kg·m², the columns Hᵢ of the velocity map), the
    velocity terms c = Hᵀ m Σᵢⱼ Hᵢⱼ' θᵢ' θⱼ' and the generalized forces M = Hᵀ Q, the
    virtual work of every force element per unit δθᵢ (N·m or N).  With n = 1 these are
    eqs. 1–3 of the paper (I = Σ m h², C = Σ m h h')."""

    def __init__(self, mech: Mechanism, op: Operation, coordinates: tuple[tuple[str, float], ...],
                 thetas0: np.ndarray | None = None, *, free_lengths: dict[str, float],
                 extra_points: tuple[str, ...] = (), guess: np.ndarray | None = None) -> None:
        from toggledyn.kinematics.multipath import MultiPath

        self.mech, self.op = mech, op
        self.system = System(mech, op, coordinates)
        ForceSet(self.system, {})
        for ref in extra_points:
            self.system.add_point(ref, ref)
        self.system.sealed = True
        if thetas0 is None:
            q = self.system.drawn_q() if guess is None else guess
            thetas0 = self.system.coordinates(q)
        self.path = MultiPath(self.system, np.asarray(thetas0, float), guess)
        self.n = self.path.n
        self.free_lengths = dict(free_lengths)
        self.forces = ForceSet(self.system, self.free_lengths)

    def mass_matrix(self, ms: MultiState) -> np.ndarray:
        """I = Hᵀ diag(m) H (n × n)."""
        m = self.system.mass_diag
        return ms.H.T @ (m[:, None] * ms.H)

    def accel_terms(self, ms: MultiState, omegas: np.ndarray) -> np.ndarray:
        """q-space acceleration at θ'' = 0: Σᵢⱼ Hᵢⱼ' θᵢ' θⱼ' (m/s², rad/s²)."""
        return np.einsum("qij,i,j->q", ms.Hp, omegas, omegas)

    def velocity_terms(self, ms: MultiState, omegas: np.ndarray) -> np.ndarray:
        """c = Hᵀ m Σᵢⱼ Hᵢⱼ' θᵢ' θⱼ' (N·m)."""
        return ms.H.T @ (self.system.mass_diag * self.accel_terms(ms, omegas))

    def forces_at(self, ms: MultiState, omegas: np.ndarray) -> tuple[ForceEval, np.ndarray]:
        """Every force element at the state: its evaluation (body-space Q, potential,
        damper power) and the generalized forces Hᵀ Q (one per coordinate)."""
        fe = self.forces.evaluate(ms.moving(omegas), 1.0)
        return fe, ms.H.T @ fe.Q

    def kinetic_energy(self, ms: MultiState, omegas: np.ndarray) -> np.ndarray:
        """Kinetic energy of every free body (J): ½ m v² + ½ I ω²."""
        m = self.system.mass_diag.reshape(-1, 3)
        v = (ms.H @ omegas).reshape(-1, 3)
        return 0.5 * np.sum(m * v * v, axis=1)
