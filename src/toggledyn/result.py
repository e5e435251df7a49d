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
    (a non-terminal condition crossed), ``"switch"`` (the independent coordinate
    changed at a limit position), ``"change_point"`` (the motion crossed a change point
    on the velocity-continuous branch), ``"impact"``, ``"stall"``…; ``name`` its label;
    ``t`` s; ``theta`` rad or m; ``omega`` rad/s or m/s.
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

    # ------------------------------------------------------------ display
    def __repr__(self) -> str:
        return (f"<SimulationResult {self.model or '?'}/{self.operation or '?'}: status "
                f"{self.status}, t_end {self.t_end * 1e3:.4g} ms, {len(self.t)} samples, "
                f"{len(self.channels)} channels, {len(self.events)} events>")

    def _repr_html_(self) -> str:
        """Jupyter: a summary table and the motion plot (inline PNG when matplotlib is
        installed), not the arrays."""
        from toggledyn.report.notebook import result_html

        return result_html(self)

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

    def units(self, mech: Any = None) -> dict[str, str]:
        """The SI unit of every series (``t``, ``theta``, ``omega``, ``alpha`` and each
        channel): ``"m"``, ``"rad"``, ``"N"``, ``"N·m"``, ``"J"``, ...; "" for a
        dimensionless series.  Channels whose unit depends on the element's kind (a
        spring's length is m, a torsion spring's rad; a joint coordinate m or rad) need
        the mechanism ``mech``: without it their unit is "?"."""
        return channel_units(self, mech)

    def _columns(self) -> dict[str, Any]:
        data = {"t": self.t, "theta": self.theta, "omega": self.omega, "alpha": self.alpha}
        data.update(self.channels)
        return data

    def to_dataframe(self, mech: Any = None) -> Any:
        """All series as a pandas DataFrame indexed by time ``t`` (s), columns named as the
        channels; ``df.attrs["units"]`` maps every column (and ``t``) to its SI unit
        (see :meth:`units`; ``mech`` resolves the element-dependent ones).  pandas is
        imported lazily (the ``data`` extra)."""
        from toggledyn.extras import require_extra

        require_extra("data", "to_dataframe()")
        import pandas as pd

        df = pd.DataFrame(self._columns()).set_index("t")
        df.attrs["units"] = self.units(mech)
        return df

    def to_csv(self, path: str, mech: Any = None) -> None:
        """Write all series to CSV, SI units, each header naming its unit
        (``t [s]``, ``theta [rad]``, ``spring.drive.force [N]`` — as a measured curve's
        header does; see :meth:`units`); the file appears only when complete.  Needs
        no pandas."""
        import csv

        from toggledyn.fileio import atomic_write

        data = self._columns()
        units = self.units(mech)

        def head(name: str) -> str:
            u = units.get(name, "")
            return f"{name} [{u}]" if u else name

        def write(tmp: str) -> None:
            with open(tmp, "w", newline="", encoding="utf-8") as fh:
                w = csv.writer(fh)
                w.writerow([head(n) for n in data])
                w.writerows(zip(*(np.asarray(v).tolist() for v in data.values()),
                                strict=True))

        atomic_write(path, write)

    def plot(self, ax: Any = None, **kw: Any) -> Any:
        """θ(t) and output travel; see :func:`toggledyn.report.plots.plot_motion`."""
        from toggledyn.report.plots import plot_motion

        return plot_motion(self, ax=ax, **kw)


def channel_units(result: SimulationResult, mech: Any = None) -> dict[str, str]:
    """SI unit of each series of ``result`` (see :meth:`SimulationResult.units`)."""
    from toggledyn.model.elements import Prismatic, RotaryDamper, TorsionSpring

    cu = result.coordinate_unit
    drive = "N·m" if cu == "rad" else "N"

    def joint_unit(name: str) -> str:
        if mech is None:
            return "?"
        try:
            return "m" if isinstance(mech.joint(name), Prismatic) else "rad"
        except KeyError:
            return "?"

    def spring_units(name: str) -> tuple[str, str]:
        if mech is None:
            return "?", "?"
        try:
            f = mech.force(name)
        except KeyError:
            return "?", "?"
        return ("rad", "N·m") if isinstance(f, TorsionSpring | RotaryDamper) else ("m", "N")

    out = {"t": "s", "theta": cu, "omega": f"{cu}/s", "alpha": f"{cu}/s²"}
    inertia = "kg·m²" if cu == "rad" else "kg"
    fixed = {"I": inertia, "C": inertia if cu == "rad" else "kg/m", "M": drive,
             "M_friction": drive, "drive_reaction": drive}
    body = {"x": "m", "y": "m", "angle": "rad", "vx": "m/s", "vy": "m/s", "omega": "rad/s",
            "kinetic": "J"}
    simple = {("reaction", "x"): "N", ("reaction", "y"): "N", ("reaction", "magnitude"): "N",
              ("reaction", "normal"): "N", ("reaction", "moment"): "N·m",
              ("latch", "fx"): "N", ("latch", "fy"): "N", ("latch", "magnitude"): "N",
              ("latch", "moment"): "N·m", ("contact", "gap"): "m", ("contact", "force"): "N",
              ("contact", "dissipated"): "J", ("friction", "energy"): "J"}
    for name in result.channels:
        parts = name.split(".")
        head, last = parts[0], parts[-1]
        unit = fixed.get(name, "")
        if head == "energy":
            unit = "J"
        elif head == "body" and len(parts) == 3:
            unit = body.get(last, "")
        elif head in ("point", "travel"):
            unit = "m"
        elif head == "spring" and len(parts) == 3:
            lu, fu = spring_units(parts[1])
            unit = lu if last == "length" else fu if last == "force" else ""
        elif head == "joint" and last == "coordinate":
            unit = joint_unit(parts[1])
        elif head == "friction" and last == "load":
            ju = joint_unit(parts[1])
            unit = "?" if ju == "?" else ("N" if ju == "m" else "N·m")
        elif head == "assembly" and len(parts) == 3:
            ju = joint_unit(parts[1])
            unit = {"theta": ju, "omega": f"{ju}/s", "alpha": f"{ju}/s²",
                    "I": "?" if ju == "?" else ("kg" if ju == "m" else "kg·m²"),
                    "M": "?" if ju == "?" else ("N" if ju == "m" else "N·m")}.get(last, "")
        elif (head, last) in simple:
            unit = simple[(head, last)]
        out[name] = unit
    return out
