"""Inverse dynamics: the drive torque (or force) that a prescribed motion needs.

Two independent routes, which must agree:

* **virtual work** — τ = I θ'' + C θ'² − M − M_f, from the generalized equation of
  motion;
* **matrix method** — the multiplier μ of the driving constraint in the body-coordinate
  equations M_b q̈ = Q + Q_f − Jᵀ[λ; μ]: the drive's generalized force is −μ.

``quasi_static_torque`` is the special case θ' = θ'' = 0 over the range of an
operation: the torque needed to move the mechanism slowly, whose largest value is the
"minimum torque required to operate the mechanism" of the paper's conclusion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from toggledyn.dynamics.generalized import Dynamics
from toggledyn.dynamics.kinetostatics import Kinetostatics


@dataclass(frozen=True)
class InverseResult:
    """Drive torque along a prescribed motion.

    ``theta``, ``omega``, ``alpha`` the motion (rad, rad/s, rad/s², or m-based);
    ``torque_virtual_work`` and ``torque_matrix`` the drive torque by the two methods
    (N·m, or N for a sliding coordinate); ``friction_moment`` the generalized friction
    moment included (N·m); ``reactions`` joint name → array of multipliers over the
    samples (revolute: force on body b from a, N; prismatic: normal N, moment N·m).
    """

    theta: np.ndarray
    omega: np.ndarray
    alpha: np.ndarray
    torque_virtual_work: np.ndarray
    torque_matrix: np.ndarray
    friction_moment: np.ndarray
    reactions: dict[str, np.ndarray]
    coordinate_unit: str = "rad"

    @property
    def max_disagreement_rel(self) -> float:
        """max |τ_vw − τ_matrix| / max |τ| — the two methods' relative disagreement."""
        scale = max(float(np.max(np.abs(self.torque_virtual_work))), 1e-300)
        return float(np.max(np.abs(self.torque_virtual_work - self.torque_matrix)) / scale)

    def to_dataframe(self) -> Any:
        """The samples as a pandas DataFrame; ``df.attrs["units"]`` gives each column's
        SI unit."""
        import pandas as pd

        df = pd.DataFrame({"theta": self.theta, "omega": self.omega, "alpha": self.alpha,
                           "torque_virtual_work": self.torque_virtual_work,
                           "torque_matrix": self.torque_matrix,
                           "friction_moment": self.friction_moment})
        u = self.coordinate_unit
        tq = "N·m" if u == "rad" else "N"
        df.attrs["units"] = {"theta": u, "omega": f"{u}/s", "alpha": f"{u}/s²",
                             "torque_virtual_work": tq, "torque_matrix": tq,
                             "friction_moment": tq}
        return df


def inverse_dynamics(dyn: Dynamics, theta: np.ndarray, omega: np.ndarray, alpha: np.ndarray,
                     friction: str = "coupled", direction: float | None = None) -> InverseResult:
    """Drive torque for the prescribed samples (θ, θ', θ'') by both methods.

    ``friction``: ``"coupled"`` (friction from the reactions of the driven motion) or
    ``"off"``.  ``direction``: sign of motion to use where θ' = 0 (default: sign of
    the next non-zero θ', else +1).
    """
    theta, omega, alpha = (np.asarray(a, float) for a in (theta, omega, alpha))
    kin = Kinetostatics(dyn.system)
    n = len(theta)
    tvw, tmx, mf = np.empty(n), np.empty(n), np.empty(n)
    reac = {jf.name: np.empty((n, 2)) for jf in kin.joints}
    nz = omega[omega != 0]
    d_default = direction if direction is not None else (
        math.copysign(1.0, nz[0]) if len(nz) else 1.0)
    for i in range(n):
        g = dyn.at(float(theta[i]), float(omega[i]))
        d = math.copysign(1.0, omega[i]) if omega[i] != 0 else d_default
        if friction == "off":
            st = kin.solve(g.ks, g.forces, g.I, g.C, float(omega[i]), d, alpha=float(alpha[i]),
                           lagged_F=np.zeros(kin.nj))
        else:
            st = kin.solve(g.ks, g.forces, g.I, g.C, float(omega[i]), d, alpha=float(alpha[i]))
        tvw[i] = g.I * alpha[i] + g.C * omega[i] ** 2 - g.M - st.Mf
        # matrix method: D'Alembert equilibrium of every body, Jᵀ [λ; μ] = Q + Q_f − M_b q̈,
        # solved afresh (not through the coefficients h used by the virtual-work route)
        ks = g.ks
        J = dyn.system.jacobian(ks.q, ks.P, ks.rel)
        qdd = ks.h * alpha[i] + ks.hp * omega[i] ** 2
        lam = np.linalg.solve(J.T, g.forces.Q + st.Qf - dyn.system.mass_diag * qdd)
        tmx[i] = -lam[-1]
        mf[i] = st.Mf
        for jf in kin.joints:
            reac[jf.name][i] = kin.reaction(jf, st.lam)
    unit = "rad" if dyn.system.drive_kind == "revolute" else "m"
    return InverseResult(theta, omega, alpha, tvw, tmx, mf, reac, unit)


def quasi_static_torque(dyn: Dynamics, theta_from: float, theta_to: float, n: int = 181,
                        friction: str = "coupled") -> InverseResult:
    """Torque needed to move the mechanism slowly (θ' = θ'' = 0) from ``theta_from`` to
    ``theta_to``; friction opposes that direction of motion."""
    th = np.linspace(theta_from, theta_to, n)
    d = math.copysign(1.0, theta_to - theta_from) if theta_to != theta_from else 1.0
    return inverse_dynamics(dyn, th, np.zeros(n), np.zeros(n), friction=friction, direction=d)
