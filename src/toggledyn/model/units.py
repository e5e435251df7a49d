"""Unit parsing at the edges of the package (model and study files, CLI).

Inside toggledyn every number is SI (m, kg, s, N, rad).  Values in files may be plain
numbers (taken as SI) or strings with units such as ``"35 mm"``, ``"1.2 kN/m"``,
``"30 deg"`` or ``"250 g*mm^2"``; :func:`to_si` converts them and checks the dimension.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

from toggledyn.errors import UnitError

#: Dimension name -> pint dimensionality string, for the fields of model files.
DIMENSIONS: dict[str, str] = {
    "length": "[length]",
    "mass": "[mass]",
    "inertia": "[mass] * [length] ** 2",
    "angle": "",
    "time": "[time]",
    "force": "[mass] * [length] / [time] ** 2",
    "torque": "[mass] * [length] ** 2 / [time] ** 2",
    "stiffness": "[mass] / [time] ** 2",
    "rotational_stiffness": "[mass] * [length] ** 2 / [time] ** 2",
    "damping": "[mass] / [time]",
    "rotational_damping": "[mass] * [length] ** 2 / [time]",
    "acceleration": "[length] / [time] ** 2",
    "velocity": "[length] / [time]",
    "angular_velocity": "1 / [time]",
    "energy": "[mass] * [length] ** 2 / [time] ** 2",
    "dimensionless": "",
}

#: The SI unit each dimension is converted to.
SI_UNITS: dict[str, str] = {
    "length": "m",
    "mass": "kg",
    "inertia": "kg*m^2",
    "angle": "rad",
    "time": "s",
    "force": "N",
    "torque": "N*m",
    "stiffness": "N/m",
    "rotational_stiffness": "N*m/rad",
    "damping": "N*s/m",
    "rotational_damping": "N*m*s/rad",
    "acceleration": "m/s^2",
    "velocity": "m/s",
    "angular_velocity": "rad/s",
    "energy": "J",
    "dimensionless": "",
}


@lru_cache(maxsize=1)
def registry() -> Any:
    """The package's pint unit registry (created on first use)."""
    import pint

    return pint.UnitRegistry()


def to_si(value: Any, dimension: str, where: str) -> float:
    """Convert a file value to an SI float.

    Parameters
    ----------
    value:
        A number (taken as already SI: m, kg, s, N, rad, ...) or a string with units.
    dimension:
        One of :data:`DIMENSIONS` (``"length"``, ``"stiffness"``, ...).
    where:
        The element and field the value belongs to, used in error messages
        (e.g. ``"springs.closing.stiffness"``).
    """
    if dimension not in DIMENSIONS:
        raise KeyError(f"unknown dimension {dimension!r}")
    if isinstance(value, bool):
        raise UnitError(
            f"expected a {dimension.replace('_', ' ')}, got the boolean {value!r}", where)
    if isinstance(value, int | float):
        out = float(value)
    elif isinstance(value, str):
        ureg = registry()
        text = value.strip()
        try:  # a bare number written as text is SI, like a plain number
            return to_si(float(text), dimension, where)
        except ValueError:
            pass
        try:
            q = ureg.Quantity(text)
        except Exception as exc:  # pint raises several exception types for bad text
            raise UnitError(
                f"cannot read {value!r} as a quantity ({exc.__class__.__name__}: {exc}); "
                f"write a number and a unit such as '{_example(dimension)}'",
                where,
            ) from None
        if not isinstance(q, ureg.Quantity):  # a bare number inside a string
            out = float(q)
        else:
            if dimension in ("angle", "dimensionless", "angular_velocity"):
                ok = q.check(DIMENSIONS[dimension]) if DIMENSIONS[dimension] else q.dimensionless
            else:
                ok = q.check(DIMENSIONS[dimension])
            if not ok:
                raise UnitError(
                    f"{value!r} has units of {q.dimensionality} but a "
                    f"{dimension.replace('_', ' ')} is expected (e.g. '{_example(dimension)}')",
                    where,
                )
            target = SI_UNITS[dimension]
            out = float(q.to(target).magnitude) if target else float(q.to("").magnitude)
    else:
        raise UnitError(
            f"expected a number or a string with units for a {dimension.replace('_', ' ')}, "
            f"got {type(value).__name__} {value!r}",
            where,
        )
    if out != out or out in (float("inf"), float("-inf")):
        raise UnitError(f"value {value!r} is not finite", where)
    return out


def _example(dimension: str) -> str:
    return {
        "length": "35 mm",
        "mass": "0.4 kg",
        "inertia": "250 g*mm^2",
        "angle": "30 deg",
        "time": "50 ms",
        "force": "120 N",
        "torque": "2.5 N*m",
        "stiffness": "1.2 kN/m",
        "rotational_stiffness": "0.8 N*m/rad",
        "damping": "5 N*s/m",
        "rotational_damping": "0.01 N*m*s/rad",
        "acceleration": "9.81 m/s^2",
        "velocity": "1 m/s",
        "angular_velocity": "10 rad/s",
        "energy": "30 J",
        "dimensionless": "0.3",
    }[dimension]
