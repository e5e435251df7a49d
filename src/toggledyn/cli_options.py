"""Checking command-line options before any work starts.

Two stages, both in the CLI's own terms (option names, units, degrees):

* argument types for ``argparse`` (:func:`number`, :func:`integer`, :func:`quantity`,
  :func:`coordinate`) reject what is never valid: text that is not a number, NaN and
  infinities, values out of range, wrong units.  ``argparse`` reports them as
  ``toggledyn run: error: argument --dt: ...`` with exit status 2.
* checks that need the model or the file system (:func:`check_rk4_step`,
  :func:`check_output_file`, :func:`check_output_dir`, :func:`check_input_file`,
  :func:`~toggledyn.extras.require_extra`) raise
  :class:`~toggledyn.errors.OptionError`, which the CLI prints as one line with exit
  status 2 — before a simulation starts.

Values with units are read by the package's one unit parser,
:func:`toggledyn.model.units.to_si`, so that the CLI takes what model files take
(``--dt 1ms``, ``--t-end "20 ms"``).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import re
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from toggledyn.errors import OptionError, ToggledynError
from toggledyn.extras import require_extra

__all__ = ["Coordinate", "check_input_file", "check_output_dir", "check_output_file",
           "check_rk4_step", "coordinate", "fmt_quantity", "integer", "number",
           "quantity", "require_extra", "resolve_curve", "times", "to_si_option"]
from toggledyn.text import echo

#: Most fixed RK4 steps one run may take (about 1 ms each: ~20 s).
MAX_RK4_STEPS = 20_000
#: Fewest fixed RK4 steps over a run (fewer is not a simulation of the motion).
MIN_RK4_STEPS = 10
#: Longest and shortest simulated time the CLI accepts, s.
MAX_T_END_S = 10.0
MIN_T_END_S = 1e-9
#: Most positions of ``toggledyn torque``.
MAX_POSITIONS = 10_001
#: Tolerance ranges of the adaptive integrators, [lower, upper]: the lowest relative
#: tolerance is the smallest scipy honours (100 machine epsilons, about 2.2e-14)
RTOL_RANGE = (100 * 2.220446049250313e-16, 0.1)
ATOL_RANGE = (1e-15, 1.0)

#: File formats ``--plot FILE`` can write (matplotlib's raster and vector formats).
PLOT_FORMATS = ("png", "pdf", "svg", "svgz", "eps", "ps", "jpg", "jpeg", "tif", "tiff",
                "webp", "pgf")


def _finite(text: str) -> float:
    """``text`` as a finite float, or ArgumentTypeError."""
    t = text.strip()
    if len(t) > 64:
        raise argparse.ArgumentTypeError(f"expected a number, got {echo(text)}")
    try:
        v = float(t)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {echo(text)}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {echo(text)}")
    return v


def _range_text(lo: float | None, hi: float | None, lo_open: bool, hi_open: bool,
                fmt: Callable[[float], str]) -> str:
    if lo is not None and hi is not None:
        return (f"{'greater than' if lo_open else 'at least'} {fmt(lo)} and "
                f"{'less than' if hi_open else 'at most'} {fmt(hi)}")
    if lo is not None:
        return f"{'greater than' if lo_open else 'at least'} {fmt(lo)}"
    if hi is not None:
        return f"{'less than' if hi_open else 'at most'} {fmt(hi)}"
    return "finite"


def _in_range(v: float, lo: float | None, hi: float | None, lo_open: bool,
              hi_open: bool) -> bool:
    if lo is not None and (v <= lo if lo_open else v < lo):
        return False
    return not (hi is not None and (v >= hi if hi_open else v > hi))


def number(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
           hi_open: bool = False, what: str = "a number") -> Callable[[str], float]:
    """An argparse type: a finite dimensionless number in the given range."""

    def parse(text: str) -> float:
        v = _finite(text)
        if not _in_range(v, lo, hi, lo_open, hi_open):
            raise argparse.ArgumentTypeError(
                f"expected {what} {_range_text(lo, hi, lo_open, hi_open, '{:g}'.format)}, "
                f"got {echo(text)}")
        return v

    parse.__name__ = "number"
    return parse


def integer(lo: int | None = None, hi: int | None = None,
            what: str = "a whole number") -> Callable[[str], int]:
    """An argparse type: an integer in [lo, hi]."""

    def parse(text: str) -> int:
        t = text.strip()
        if len(t) > 20 or not t.lstrip("+-").isdigit():
            raise argparse.ArgumentTypeError(f"expected {what}, got {echo(text)}")
        v = int(t)
        if not _in_range(v, lo, hi, False, False):
            raise argparse.ArgumentTypeError(
                f"expected {what} {_range_text(lo, hi, False, False, str)}, got {echo(text)}")
        return v

    parse.__name__ = "integer"
    return parse


#: A number and one unit word (letters only: ``ms``, ``us``, ``µs``, ``deg``, ``mm``)
_NUMBER_UNIT = re.compile(r"([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*([A-Za-zµμ°]+)")

#: (SI unit name, display units as (name, factor from SI)) per dimension
_DISPLAY: dict[str, tuple[tuple[str, float], ...]] = {
    "time": (("s", 1.0), ("ms", 1e-3), ("µs", 1e-6), ("ns", 1e-9)),
    "angle": (("deg", math.pi / 180),),
    "length": (("m", 1.0), ("mm", 1e-3), ("µm", 1e-6)),
}

_EXAMPLES = {"time": "'1 ms'", "angle": "'30 deg'", "length": "'10 mm'"}


def fmt_quantity(v: float, dimension: str) -> str:
    """An SI value with a readable unit (``0.001`` s → ``'1 ms'``; angles in deg)."""
    units = _DISPLAY.get(dimension)
    if not units:
        return f"{v:g}"
    if v == 0:
        return f"0 {units[0][0]}"
    for name, k in units:
        if abs(v) >= k or (name, k) == units[-1]:
            return f"{v / k:.4g} {name}"
    return f"{v:g}"  # pragma: no cover - the loop always returns


def to_si_option(text: str, dimension: str, bare_unit: str | None = None) -> float:
    """``text`` (a number, in ``bare_unit`` or SI when None, or a number with a unit)
    as an SI float; ArgumentTypeError on anything else."""
    from toggledyn.model.units import SI_UNITS, to_si

    t = text.strip()
    ex = _EXAMPLES.get(dimension, "'1'")
    bare = bare_unit or SI_UNITS.get(dimension) or ""
    if len(t) > 64:
        raise argparse.ArgumentTypeError(
            f"expected a {dimension} such as {ex} or a plain number ({bare}), got {echo(text)}")
    try:
        v = float(t)
    except ValueError:
        v = None  # type: ignore[assignment]
    if v is not None:
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"expected a finite {dimension}, got {echo(text)}")
        if bare_unit is None:
            return v
        return to_si(f"{t} {bare_unit}", dimension, "option")
    m = _NUMBER_UNIT.fullmatch(t)
    if m is None:  # one number and one unit word: no bare unit, no '1 2 ms', no '1,5 ms'
        raise argparse.ArgumentTypeError(
            f"expected a {dimension} such as {ex} (one number and a unit) or a plain number "
            f"({bare}), got {echo(text)}")
    if not math.isfinite(float(m.group(1))):
        raise argparse.ArgumentTypeError(f"expected a finite {dimension}, got {echo(text)}")
    try:
        out = to_si(f"{m.group(1)} {m.group(2)}", dimension, "option")
    except ToggledynError:
        raise argparse.ArgumentTypeError(
            f"expected a {dimension} such as {ex} or a plain number ({bare}), got {echo(text)}"
        ) from None
    except Exception:  # pint's own parser errors on hostile text
        raise argparse.ArgumentTypeError(
            f"expected a {dimension} such as {ex} or a plain number ({bare}), got {echo(text)}"
        ) from None
    if not math.isfinite(out):
        raise argparse.ArgumentTypeError(f"expected a finite {dimension}, got {echo(text)}")
    return out


def quantity(dimension: str, lo: float | None = None, hi: float | None = None, *,
             lo_open: bool = False, hi_open: bool = False,
             bare_unit: str | None = None) -> Callable[[str], float]:
    """An argparse type: a quantity of ``dimension`` (``"time"``, ``"angle"``,
    ``"length"``) in the SI range [lo, hi] (open ends as asked), returned in SI; a
    plain number is in ``bare_unit`` (SI when None)."""

    def parse(text: str) -> float:
        v = to_si_option(text, dimension, bare_unit)
        if not _in_range(v, lo, hi, lo_open, hi_open):
            rng = _range_text(lo, hi, lo_open, hi_open, lambda x: fmt_quantity(x, dimension))
            raise argparse.ArgumentTypeError(
                f"expected a {dimension} {rng}, got {echo(text)}")
        return v

    parse.__name__ = dimension
    return parse


def times(text: str) -> tuple[float, ...]:
    """An argparse type: explicit output times (s) — ``start:step:stop`` such as
    ``0:0.001:0.03`` or ``0:1ms:30ms``, or a comma list ``0,5ms,12ms``."""
    from toggledyn.model.integration import parse_times

    try:
        return parse_times(text, "--t-out")
    except ToggledynError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--t-out: ")) from None


@dataclass(frozen=True)
class Coordinate:
    """A coordinate given on the command line, not yet converted: a plain number is
    degrees for a turning drive and millimetres for a sliding one."""

    text: str
    value: float | None  # the plain number, or None when the text has a unit

    def to_si(self, revolute: bool, option: str) -> float:
        """The coordinate in rad (turning drive) or m (sliding drive)."""
        if self.value is not None:
            return math.radians(self.value) if revolute else self.value * 1e-3
        dim = "angle" if revolute else "length"
        try:
            return to_si_option(self.text, dim)
        except argparse.ArgumentTypeError as exc:
            kind = "turns" if revolute else "slides"
            raise OptionError(f"{option}: the drive {kind}, so {exc}") from None


def coordinate(text: str) -> Coordinate:
    """An argparse type: a drive coordinate (``30``, ``"30 deg"``, ``"0.5 rad"``,
    ``"12 mm"``); converted by :meth:`Coordinate.to_si` once the drive is known."""
    t = text.strip()
    try:
        v = float(t)
    except ValueError:
        for dim in ("angle", "length"):
            try:
                to_si_option(t, dim)
                return Coordinate(t, None)
            except argparse.ArgumentTypeError:
                pass
        raise argparse.ArgumentTypeError(
            f"expected an angle such as '30 deg' or a length such as '12 mm' (a plain "
            f"number is deg, or mm for a sliding drive), got {echo(text)}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a finite coordinate, got {echo(text)}")
    return Coordinate(t, v)


# --------------------------------------------------------------------- stage two
def check_rk4_step(dt: float, t_end: float) -> None:
    """Refuse an RK4 step that makes fewer than :data:`MIN_RK4_STEPS` or more than
    :data:`MAX_RK4_STEPS` steps over ``t_end`` (both s)."""
    steps = t_end / dt
    if steps > MAX_RK4_STEPS:
        raise OptionError(
            f"--dt {fmt_quantity(dt, 'time')} makes {steps:,.0f} RK4 steps over the "
            f"{fmt_quantity(t_end, 'time')} run; at most {MAX_RK4_STEPS:,} are allowed "
            f"(--dt at least {fmt_quantity(t_end / MAX_RK4_STEPS, 'time')}), or shorten "
            "the run with --t-end")
    if steps < MIN_RK4_STEPS:
        raise OptionError(
            f"--dt {fmt_quantity(dt, 'time')} makes only {steps:.3g} RK4 steps over the "
            f"{fmt_quantity(t_end, 'time')} run; give --dt at most "
            f"{fmt_quantity(t_end / MIN_RK4_STEPS, 'time')} (default: run time / 2000)")


def _writable_dir(d: Path) -> Path:
    """The nearest existing ancestor of ``d`` (``d`` itself when it exists)."""
    p = d
    while not p.exists():
        if p.parent == p:
            break
        p = p.parent
    return p


def _check_creatable(target: Path, option: str, what: str) -> None:
    """Try a file in the nearest existing folder of ``target`` (permissions alone do not
    tell, e.g. for root or on a read-only file system)."""
    anc = _writable_dir(target.parent if what == "file" else target)
    if anc.exists() and not anc.is_dir():
        raise OptionError(f"{option} {echo(target)}: {echo(anc)} is a file, not a folder; "
                          "give a path in an existing folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".toggledyn-probe-", dir=anc)
    except OSError as exc:
        raise OptionError(f"{option} {echo(target)}: cannot write into {echo(anc)} "
                          f"({exc.strerror or exc}); give a path in a folder you can write "
                          "to") from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(probe)


def check_output_file(path: str | None, option: str,
                      formats: tuple[str, ...] | None = None) -> None:
    """Refuse an output file path that cannot be written (a folder, a read-only file,
    a folder without write permission, a name too long) or, with ``formats``, has an
    unknown suffix."""
    if path is None:
        return
    try:
        _check_output_file(path, option, formats)
    except OSError as exc:  # the file system refuses the name itself
        raise OptionError(f"{option} {echo(path)}: {exc.strerror or exc}") from None


def _check_output_file(path: str, option: str, formats: tuple[str, ...] | None) -> None:
    if not str(path).strip():
        raise OptionError(f"{option}: expected a file name, got an empty string")
    target = Path(path)
    if target.is_dir():
        raise OptionError(f"{option} {echo(path)} is a folder; give a file name "
                          f"such as {echo(str(target / ('out.' + (formats or ('csv',))[0])))}")
    if formats is not None:
        fmt = target.suffix.lstrip(".").lower()
        if fmt and fmt not in formats:
            raise OptionError(f"{option} {echo(path)}: cannot write the format {echo(fmt)}; "
                              f"use one of {', '.join('.' + f for f in formats)}")
    if target.exists() and not target.is_file():
        raise OptionError(f"{option} {echo(path)} exists and is not a regular file (a "
                          "device, pipe or socket); give a file name")
    if target.exists() and not os.access(target, os.W_OK):
        raise OptionError(f"{option} {echo(path)} exists and is read-only; give another "
                          "file name or make it writable")
    _check_creatable(target, option, "file")


def check_output_dir(path: str | None, option: str) -> None:
    """Refuse an output folder that is a file or cannot be created or written."""
    if path is None:
        return
    try:
        _check_output_dir(path, option)
    except OSError as exc:  # the file system refuses the name itself
        raise OptionError(f"{option} {echo(path)}: {exc.strerror or exc}") from None


def _check_output_dir(path: str, option: str) -> None:
    if not str(path).strip():
        raise OptionError(f"{option}: expected a folder name, got an empty string")
    target = Path(path)
    if target.exists() and not target.is_dir():
        raise OptionError(f"{option} {echo(path)} is a file; give a folder (it is created "
                          "if it does not exist)")
    _check_creatable(target, option, "dir")


def resolve_curve(path: str | None) -> str | None:
    """A ``--measured`` curve: ``path`` itself when it exists, else the bundled sample
    curve of that name (``fourbar-toggle-travel.csv``, in ``toggledyn/examples/curves``)."""
    if path is None or Path(path).exists():
        return path
    from importlib import resources

    base = Path(str(resources.files("toggledyn.examples"))) / "curves"
    for name in (path, f"{path}.csv"):
        p = base / name
        if Path(name).name == name and p.is_file():
            return str(p)
    return path


#: Largest input file (model, study, measured curve) the CLI reads, bytes.
MAX_INPUT_BYTES = 100 * 2**20


def check_input_file(path: str | None, option: str) -> None:
    """Refuse an input file that does not exist, is a folder, a device or pipe (reading
    it could block for ever), cannot be read, is larger than :data:`MAX_INPUT_BYTES` or
    is not UTF-8 text."""
    if path is None:
        return
    p = Path(path)
    try:
        exists = p.exists()
    except OSError as exc:  # a name too long for the file system
        raise OptionError(f"{option} {echo(path)}: {exc.strerror or exc}") from None
    if not exists:
        raise OptionError(f"{option} {echo(path)}: no such file")
    if p.is_dir():
        raise OptionError(f"{option} {echo(path)} is a folder; give a file")
    if not p.is_file():
        raise OptionError(f"{option} {echo(path)} is not a regular file (a device, pipe or "
                          "socket); give a text file")
    try:
        size = p.stat().st_size
        if size > MAX_INPUT_BYTES:
            raise OptionError(f"{option} {echo(path)} is {size / 2**20:.0f} MB; the most "
                              f"toggledyn reads is {MAX_INPUT_BYTES // 2**20} MB")
        data = p.read_bytes()
    except OSError as exc:
        raise OptionError(f"{option} {echo(path)}: cannot read the file "
                          f"({exc.strerror or exc})") from None
    try:
        data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        raise OptionError(f"{option} {echo(path)} is not UTF-8 text (byte "
                          f"0x{data[exc.start]:02x} on line {line}); save it as UTF-8") from None
