"""toggledyn — dynamics and design of spring-operated toggle mechanisms.

The public API::

    import toggledyn as td
    mech = td.load_model("fourbar-toggle")      # a bundled example or a path
    res = td.simulate(mech)                      # adaptive integration of the first operation
    dyn = td.Dynamics(mech)                      # I(θ), C(θ), M(θ), kinematic coefficients

Everything inside is SI (m, kg, s, N, rad).  Importing toggledyn loads neither
matplotlib nor pandas.
"""

from __future__ import annotations

from toggledyn.dynamics.generalized import Dynamics, Generalized
from toggledyn.dynamics.integrate import RK4, Adaptive, simulate
from toggledyn.errors import (
    AssemblyError,
    BranchChangeError,
    LockupError,
    ModelError,
    SimulationError,
    ToggledynError,
    UnitError,
)
from toggledyn.examples import example_names, example_path, resolve_model
from toggledyn.kinematics.path import ChangePoint, DeadCentre, Path
from toggledyn.kinematics.system import KinState, System
from toggledyn.model.elements import (
    Body,
    Damper,
    Force,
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
from toggledyn.model.loader import model_from_dict
from toggledyn.result import Event, SimulationResult

__version__ = "0.1.0"


def load_model(source: str) -> Mechanism:
    """Load a model from a TOML file path or a bundled example's name."""
    from toggledyn.model.loader import load_model as _load

    return _load(resolve_model(source))


__all__ = [
    "RK4", "Adaptive", "AssemblyError", "Body", "BranchChangeError", "ChangePoint", "Damper",
    "DeadCentre", "Dynamics", "Event",
    "Force", "Generalized", "KinState", "LockupError", "Mechanism", "ModelError", "Operation",
    "Path", "Prismatic", "Revolute", "RotaryDamper", "SimulationError", "SimulationResult",
    "Spring", "StopCondition", "System", "ToggledynError", "Torque", "TorsionSpring",
    "UnitError", "example_names", "example_path", "load_model", "model_from_dict",
    "resolve_model", "simulate",
]
