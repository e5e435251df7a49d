"""Result objects of analyses: frozen time series with named channels."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: The books' resolution: residuals are relative to the energy converted, but to no less
#: than this share of the energy held (round-off of the stored energies).
BOOKS_RESOLUTION = 1e-6


@dataclass(frozen=True)
class Event:
    """Something that happened during a simulation.

    ``kind``: ``"stop"`` (a stop condition), ``"lockup"``, ``"t_end"``, ``"mark"``
    (a non-terminal condition crossed); ``name`` its label; ``t`` s; ``theta`` rad or
    m; ``omega`` rad/s or m/s.
    """

    kind: str
    name: str
    t: float
    theta: float
    omega: float
    detail: str = ""
    data: dict[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        out = {"kind": self.kind, "name": self.name, "t_s": self.t, "theta": self.theta,
               "omega": self.omega, "detail": self.detail}
        out.update(self.data)
        return out


@dataclass(frozen=True)
class SimulationResult:
    """A simulated motion.

    Arrays have time first.  ``t`` s, ``theta`` (rad or m), ``omega`` = θ',
    ``alpha`` = θ''; ``channels`` maps names to arrays of the same length:

    * ``body.NAME.x|y`` (CG, m), ``body.NAME.angle`` (rad), ``body.NAME.vx|vy`` (m/s),
      ``body.NAME.omega`` (rad/s), ``body.NAME.kinetic`` (J);
    * ``spring.NAME.length`` (m or rad), ``spring.NAME.force`` (N or N·m);
    * ``energy.kinetic``, ``energy.potential``, ``energy.dissipated`` (dampers),
      ``energy.total`` (kinetic + potential), ``energy.friction``, ``energy.impact``,
      ``energy.closure`` (change of the energy books, ≈ 0), J;
    * ``reaction.JOINT.x|y|magnitude`` (revolute, force on body b from body a, N),
      ``reaction.JOINT.normal|moment|magnitude`` (prismatic, N and N·m),
      ``friction.JOINT.load`` (N·m or N), ``friction.JOINT.energy`` (J);
    * ``latch.BODY.fx|fy|moment|magnitude`` — the wrench the latch exerts to hold each
      locked body (N, N·m about its CG);
    * ``I``, ``C``, ``M`` — the generalized quantities along the motion.
    """

    t: np.ndarray
    theta: np.ndarray
    omega: np.ndarray
    alpha: np.ndarray
    channels: dict[str, np.ndarray]
    events: tuple[Event, ...]
    success: bool
    message: str
    status: str
    settings: dict[str, Any] = field(default_factory=dict)
    model: str = ""
    operation: str = ""
    coordinate_unit: str = "rad"
    output: str | None = None
    joints: tuple[str, ...] = ()

    # ------------------------------------------------------------ derived
    @property
    def t_end(self) -> float:
        return float(self.t[-1])

    @property
    def energy_drift_rel(self) -> float:
        """max |E(t) − E(0)| / max kinetic energy, E = kinetic + potential energy.

        The relative change of total mechanical energy: meaningful when nothing
        dissipates (no friction, dampers or impacts); relative to the largest kinetic
        energy reached, i.e. to the energy actually converted.
        """
        E = self.channels["energy.total"]
        return float(np.max(np.abs(E - E[0])) / self._energy_scale())

    def _energy_scale(self) -> float:
        """The energy converted (largest kinetic energy or energy released), but at
        least :data:`BOOKS_RESOLUTION` of the energy held: a run a few ns long converts
        almost nothing, and its round-off must not read as a residual of order 1."""
        T = self.channels["energy.kinetic"]
        V = self.channels["energy.potential"]
        released = float(np.max(np.abs(V - V[0])))
        held = float(np.max(np.abs(V))) + float(np.max(np.abs(T)))
        return max(float(np.max(np.abs(T))), released, BOOKS_RESOLUTION * held, 1e-300)

    @property
    def energy_released(self) -> float:
        """Energy released by springs, gravity and loads: V(0) − V(t_end), J."""
        V = self.channels["energy.potential"]
        return float(V[0] - V[-1])

    @property
    def closure_residual_rel(self) -> float:
        """Energy books' residual: max |ΔT + ΔV + E_dampers + E_friction| over the motion,
        relative to the largest energy released (or kinetic energy reached)."""
        return float(np.max(np.abs(self.channels["energy.closure"])) / self._energy_scale())

    @property
    def impacts(self) -> list[Event]:
        """Every impact on a hard stop, in time order (speeds, loss, Rayleigh split)."""
        return [e for e in self.events if e.kind == "impact"]

    @property
    def friction_loss(self) -> dict[str, float]:
        """Friction loss per joint and ``total`` at the end, J (the paper's eq. 7)."""
        out = {j: float(self.channels[f"friction.{j}.energy"][-1]) for j in self.joints}
        out["total"] = float(sum(out.values()))
        return out

    def __getitem__(self, name: str) -> np.ndarray:
        base = {"t": self.t, "theta": self.theta, "omega": self.omega, "alpha": self.alpha}
        if name in base:
            return base[name]
        try:
            return self.channels[name]
        except KeyError:
            raise KeyError(f"no channel {name!r}; channels: {', '.join(self.channels)}") from None

    def summary(self) -> dict[str, Any]:
        """The documented JSON summary (SI units; keys end in their unit)."""
        return {
            "model": self.model,
            "operation": self.operation,
            "success": self.success,
            "status": self.status,
            "message": self.message,
            "t_end_s": self.t_end,
            "theta_start": float(self.theta[0]),
            "theta_end": float(self.theta[-1]),
            "theta_end_rad" if self.coordinate_unit == "rad" else "theta_end_m":
                float(self.theta[-1]),
            "omega_end": float(self.omega[-1]),
            "coordinate_unit": self.coordinate_unit,
            "kinetic_energy_end_J": float(self.channels["energy.kinetic"][-1]),
            "kinetic_energy_max_J": float(np.max(self.channels["energy.kinetic"])),
            "energy_drift_rel": self.energy_drift_rel,
            "energy_released_J": self.energy_released,
            "friction_loss_J": self.friction_loss,
            "damper_loss_J": float(self.channels["energy.dissipated"][-1]),
            "impact_loss_J": float(self.channels["energy.impact"][-1]),
            "impacts": len(self.impacts),
            "closure_residual_rel": self.closure_residual_rel,
            "events": [e.as_dict() for e in self.events],
            "settings": self.settings,
            "samples": len(self.t),
        }

    def to_json(self) -> str:
        """The summary as strict JSON (non-finite numbers as null)."""
        from toggledyn.text import dumps_json

        return dumps_json(self.summary())

    def _columns(self) -> dict[str, Any]:
        data = {"t": self.t, "theta": self.theta, "omega": self.omega, "alpha": self.alpha}
        data.update(self.channels)
        return data

    def to_dataframe(self) -> Any:
        """All series as a pandas DataFrame indexed by time (pandas imported lazily;
        needs the ``data`` extra)."""
        from toggledyn.extras import require_extra

        require_extra("data", "to_dataframe()")
        import pandas as pd

        return pd.DataFrame(self._columns()).set_index("t")

    def to_csv(self, path: str) -> None:
        """Write all series to CSV (SI units; first column ``t``, then the column names
        of :attr:`channels`); the file appears only when complete.  Needs no pandas."""
        import csv

        from toggledyn.fileio import atomic_write

        data = self._columns()

        def write(tmp: str) -> None:
            with open(tmp, "w", newline="", encoding="utf-8") as fh:
                w = csv.writer(fh)
                w.writerow(data)
                w.writerows(zip(*(np.asarray(v).tolist() for v in data.values()),
                                strict=True))

        atomic_write(path, write)

    def plot(self, ax: Any = None, **kw: Any) -> Any:
        """θ(t) and output travel; see :func:`toggledyn.report.plots.plot_motion`."""
        from toggledyn.report.plots import plot_motion

        return plot_motion(self, ax=ax, **kw)

