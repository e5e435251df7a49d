"""Unit parsing at the edges of the package (model and study files, CLI).

Inside toggledyn every number is SI (m, kg, s, N, rad).  Values in files may be plain
numbers (taken as SI) or strings with units such as ``"35 mm"``, ``"1.2 kN/m"``,
``"30 deg"`` or ``"250 g*mm^2"``; :func:`to_si` converts them and checks the dimension.
"""

from __future__ import annotations

import math
import re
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


#: The largest plausible magnitude of each dimension (SI).  A value beyond it is a typo
#: in the number, the exponent or the unit (``"1e300 m"``, ``"5 km"`` for a link) and is
#: refused where it is read, before it can overflow a computation.
PLAUSIBLE_MAX: dict[str, float] = {
    "length": 1e3,                  # m: a mechanism larger than a kilometre
    "mass": 1e6,                    # kg
    "inertia": 1e6,                 # kg*m^2
    "angle": 1e3,                   # rad (about 160 turns)
    "time": 1e4,                    # s
    "force": 1e9,                   # N
    "torque": 1e9,                  # N*m
    "stiffness": 1e12,              # N/m (a rigid steel contact is about 1e9 to 1e10)
    "rotational_stiffness": 1e9,    # N*m/rad
    "damping": 1e9,                 # N*s/m
    "rotational_damping": 1e6,      # N*m*s/rad
    "acceleration": 1e5,            # m/s^2 (10,000 g)
    "velocity": 1e5,                # m/s (wave speeds in solids are about 5e3)
    "angular_velocity": 1e5,        # rad/s
    "energy": 1e9,                  # J
    "dimensionless": 1e6,
}

#: A non-zero magnitude below this is not a physical value of any field (a denormal or a
#: lost exponent sign) and is refused; exactly 0 is allowed where the field allows it.
PLAUSIBLE_MIN = 1e-30

#: The longest unit string read (longer text is refused before it is parsed).
MAX_TEXT = 80

_NUMBER = r"[+-]?(?:\d{1,30}(?:\.\d{0,30})?|\.\d{1,30})(?:[eE][+-]?\d{1,4})?"
_NUMBER_RE = re.compile(_NUMBER)
_FACTOR = r"\(*[^\W\d]+(?:(?:\^|\*\*)[+-]?\d{1,2}(?:\.\d{1,2})?)?\)*"
_UNIT_RE = re.compile(rf"{_FACTOR}(?:(?:[ \t]*[*/][ \t]*|[ \t]+){_FACTOR})*")
_QUANTITY_RE = re.compile(rf"\s*({_NUMBER})(?:[ \t]*(\S.*?))?\s*")

#: Units of plane angle (pint counts them dimensionless): the power of an angle unit in a
#: value is checked separately from the pint dimension, so that ``mu = "30 deg"`` or an
#: angle in percent is refused rather than silently converted.
_ANGLE_UNITS = {"radian", "degree", "arcminute", "arcsecond", "turn", "gradian",
                "revolutions_per_minute", "revolutions_per_second", "revolution"}
#: The powers of an angle unit each dimension accepts (N*m or N*m/rad for a torsion spring).
_ANGLE_POWERS: dict[str, tuple[int, ...]] = {
    "angle": (1,), "angular_velocity": (1,), "rotational_stiffness": (0, -1),
    "rotational_damping": (0, -1)}


def plain_number(text: str) -> float | None:
    """``text`` as a float if it is one plain decimal number (no ``nan``, ``inf``, ``1_0``,
    decimal comma or absurd digit count), else None."""
    text = text.strip()
    return float(text) if len(text) <= MAX_TEXT and _NUMBER_RE.fullmatch(text) else None


def shown(value: Any, limit: int = 60) -> str:
    """``repr(value)`` cut to about ``limit`` characters, for error messages."""
    try:
        text = repr(value)
    except Exception:
        text = f"<{type(value).__name__}>"
    if len(text) > limit:
        n = len(value) if isinstance(value, str) else len(text)
        text = f"{text[:limit - 15]}... ({n} characters)"
    return text


@lru_cache(maxsize=1)
def registry() -> Any:
    """The package's pint unit registry (created on first use).  pint keeps its parsed
    definitions in the user's cache directory (``cache_folder=":auto:"``: about 0.06 s
    to create instead of 0.2 s); where that directory cannot be written the registry is
    built without a cache."""
    import os

    import pint
    from platformdirs import user_cache_dir  # a dependency of pint's

    folder = user_cache_dir("pint")
    parent = os.path.dirname(folder) or "."
    writable = os.access(folder if os.path.isdir(folder) else parent, os.W_OK)
    return pint.UnitRegistry(cache_folder=":auto:" if writable else None)


def parse_quantity(value: str, expected: str, where: str) -> tuple[float, Any]:
    """Read ``value`` strictly as one number followed by one unit expression.

    Returns the number and the pint unit (None for a bare number).  Refused: no number
    (``"mm"``), two numbers (``"2 3 mm"``), a decimal comma (``"1,5 mm"``), a number
    with absurdly many digits, ``nan``/``inf``, text longer than :data:`MAX_TEXT`, and
    unit names pint does not know.  ``expected`` (e.g. ``"a length such as '35 mm'"``)
    completes the messages.
    """
    if len(value) > MAX_TEXT:
        raise UnitError(f"{shown(value)} is too long to be a quantity (at most {MAX_TEXT} "
                        f"characters); expected {expected}", where)
    m = _QUANTITY_RE.fullmatch(value)
    if m is None:
        raise UnitError(f"cannot read {shown(value)}: a quantity is one number followed by "
                        f"one unit (decimal point, not comma); expected {expected}", where)
    number, unit = m.group(1), m.group(2)
    magnitude = float(number)
    if unit is None:
        return magnitude, None
    if (unit[0] in "+-.,0123456789" or not _UNIT_RE.fullmatch(unit)
            or unit.count("(") != unit.count(")")):
        raise UnitError(f"cannot read {shown(value)}: after the number {number} comes "
                        f"{shown(unit)}, which is not a unit (one number, then one unit; "
                        f"decimal point, not comma); expected {expected}", where)
    try:
        units = registry().Unit(unit)
    except Exception as exc:
        raise UnitError(f"cannot read the unit {shown(unit)} of {shown(value)} "
                        f"({exc.__class__.__name__}); expected {expected}", where) from None
    return magnitude, units


def _angle_power(units: Any, where: str, value: str, expected: str) -> int:
    """The power of angle units in ``units``; other dimensionless units are refused."""
    ureg = registry()
    power = 0
    for name, exp in units._units.items():
        if name in _ANGLE_UNITS or name.endswith("radian"):
            if exp != int(exp):
                raise UnitError(f"{shown(value)}: fractional power of an angle unit; expected "
                                f"{expected}", where)
            power += int(exp)
        elif ureg.Unit(name).dimensionless:
            raise UnitError(f"{shown(value)}: the unit {name!r} is a pure number, not a "
                            f"physical unit; expected {expected}", where)
    return power


def _expected(dimension: str) -> str:
    if dimension == "dimensionless":
        return "a plain number such as 0.3"
    article = "an" if dimension[0] in "aeiou" else "a"
    return f"{article} {dimension.replace('_', ' ')} such as '{_example(dimension)}'"


def check_range(out: float, dimension: str, where: str, given: Any,
                largest: float | None = None) -> float:
    """Return ``out`` if it is finite and of plausible magnitude for ``dimension``.

    ``largest`` overrides :data:`PLAUSIBLE_MAX` (for fields with their own units).
    """
    if not math.isfinite(out):
        raise UnitError(f"value {shown(given)} is not finite; expected "
                        f"{_expected(dimension)}", where)
    top = PLAUSIBLE_MAX[dimension] if largest is None else largest
    unit = SI_UNITS.get(dimension, "")
    if abs(out) > top:
        raise UnitError(f"{shown(given)} ({out:.3g} {unit}".rstrip() + f") is beyond the "
                        f"plausible range |value| <= {top:g} {unit}".rstrip()
                        + "; check the number, its exponent and the unit", where)
    if out != 0.0 and abs(out) < PLAUSIBLE_MIN:
        raise UnitError(f"{shown(given)} ({out:.3g} {unit}".rstrip() + f") is too small to be "
                        f"a physical value (non-zero and below {PLAUSIBLE_MIN:g}); write 0 "
                        "or check the exponent", where)
    return out


def to_si(value: Any, dimension: str, where: str, *, largest: float | None = None) -> float:
    """Convert a file value to an SI float.

    Parameters
    ----------
    value:
        A number (taken as already SI: m, kg, s, N, rad, ...) or a string of one number
        and one unit (``"35 mm"``; a bare number in a string is SI too).  Dimensionless
        fields take plain numbers only.
    dimension:
        One of :data:`DIMENSIONS` (``"length"``, ``"stiffness"``, ...).
    where:
        The element and field the value belongs to, used in error messages
        (e.g. ``"springs.closing.stiffness"``).
    largest:
        The largest plausible magnitude (SI) instead of :data:`PLAUSIBLE_MAX`.

    Raises :class:`UnitError` naming ``where``, the value given and the form expected,
    for wrong types, unreadable or ambiguous text, a wrong dimension, a non-finite value
    or an implausible magnitude.
    """
    if dimension not in DIMENSIONS:
        raise KeyError(f"unknown dimension {dimension!r}")
    expected = _expected(dimension)
    if isinstance(value, bool):
        raise UnitError(f"expected {expected}, got the boolean {value!r}", where)
    if isinstance(value, int):
        if abs(value) > 10**18:  # before float(): a huge literal would overflow
            raise UnitError(f"{shown(value)} is beyond the plausible range of a "
                            f"{dimension.replace('_', ' ')}; check the number", where)
        out = float(value)
    elif isinstance(value, float):
        out = value
    elif isinstance(value, str):
        magnitude, units = parse_quantity(value, expected, where)
        check_range(magnitude, "dimensionless", where, value, math.inf)  # a denormal typed
        if units is None:  # a bare number written as text is SI, like a plain number
            out = magnitude
        elif dimension == "dimensionless":
            raise UnitError(f"{shown(value)} has a unit, but this field is a pure number; "
                            f"expected {expected}", where)
        else:
            powers = _ANGLE_POWERS.get(dimension, (0,))
            angle = _angle_power(units, where, value, expected)
            dims = DIMENSIONS[dimension]
            ok = (units.dimensionless if not dims else registry().Quantity(1, units).check(dims))
            if not ok or angle not in powers:
                got = (f"units of {registry().Quantity(1, units).dimensionality}" if not ok
                       else "no angle unit" if angle == 0 else "an angle unit")
                raise UnitError(f"{shown(value)} has {got} but a "
                                f"{dimension.replace('_', ' ')} is expected "
                                f"(e.g. '{_example(dimension)}')", where)
            target = SI_UNITS[dimension]
            try:
                out = float(registry().Quantity(magnitude, units).to(target).magnitude)
            except (OverflowError, ArithmeticError):
                out = math.inf
            if out == 0.0 and magnitude != 0.0:  # underflow in the conversion
                out = math.copysign(PLAUSIBLE_MIN / 2, magnitude)
    else:
        raise UnitError(f"expected {expected} (a number, or a string with units), got "
                        f"{type(value).__name__} {shown(value)}", where)
    if (dimension == "angle" and abs(out) > 2 * math.pi + 1e-9
            and (not isinstance(value, str) or parse_quantity(value, expected, where)[1] is None)):
        raise UnitError(f"{shown(value)} without a unit is read as radians, more than a full "
                        f"turn ({math.degrees(out):.4g} deg); if degrees are meant write "
                        f"'{value} deg', else write the angle with its unit", where)
    return check_range(out, dimension, where, value, largest)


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
