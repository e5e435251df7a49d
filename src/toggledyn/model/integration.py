"""Integrator settings as users give them: tolerances, largest step, output times.

One reader and one set of checks for the three places a user sets the adaptive
integrator — the command line (``--rtol``, ``--atol``, ``--max-step``, ``--t-out``), the
Python API (``toggledyn.simulate(..., rtol=, atol=, max_step=, t_out=)``) and a model
file's ``[[operations]]`` table (``rtol``, ``atol``, ``max_step``, ``t_out``):

* :func:`parse_times` reads explicit output times: ``"0:0.001:0.03"`` (start:step:stop,
  s), the same with units (``"0:1ms:30ms"``), a comma list (``"0, 5ms, 12 ms"``) or a
  list of numbers / quantities;
* :func:`check_tolerances` refuses what scipy would silently change: a relative
  tolerance below :data:`RTOL_MIN` (scipy raises it to 100·ε without failing, so the run
  would be reported at a tolerance it did not use), a negative or non-finite absolute
  tolerance, a largest step that is not > 0.

All values SI (s); no numerics here.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any

from toggledyn.errors import ModelError

__all__ = ["MAX_OUTPUT_TIMES", "RTOL_MIN", "check_t_out", "check_tolerances", "parse_times"]

#: The smallest relative tolerance scipy's Runge–Kutta integrators honour (100 ε);
#: below it ``solve_ivp`` silently uses this value instead.
RTOL_MIN = 100 * 2.220446049250313e-16
#: Most output times one run may ask for.
MAX_OUTPUT_TIMES = 1_000_000


def _time(value: Any, where: str) -> float:
    from toggledyn.model.units import to_si

    if isinstance(value, str):
        value = value.strip()
    return to_si(value, "time", where)


def parse_times(value: Any, where: str) -> tuple[float, ...]:
    """Explicit output times (s, strictly increasing, ≥ 0) from ``value``.

    ``value``: ``"start:step:stop"`` (each a number in s or a time with a unit; the
    stop is included when it lies on the grid to 1e-9 of a step), a comma list of
    times, or a sequence of numbers / time strings.  Raises :class:`ModelError` naming
    ``where`` and the accepted forms.
    """
    forms = ("give start:step:stop such as '0:0.001:0.03' or '0:1ms:30ms', a comma list "
             "such as '0, 5 ms, 12 ms', or a list of times")
    if isinstance(value, str):
        text = value.strip()
        if len(text) > 10_000:
            raise ModelError(f"output times text is too long; {forms}", where)
        if ":" in text:
            parts = text.split(":")
            if len(parts) != 3:
                raise ModelError(f"expected start:step:stop, got {text!r}; {forms}", where)
            start, step, stop = (_time(p, f"{where} ({name})")
                                 for p, name in zip(parts, ("start", "step", "stop"),
                                                    strict=True))
            if not step > 0:
                raise ModelError(f"the step of {text!r} must be > 0 s", where)
            if stop < start:
                raise ModelError(f"the stop of {text!r} lies before its start", where)
            n = math.floor((stop - start) / step + 1e-9)
            if n + 1 > MAX_OUTPUT_TIMES:
                raise ModelError(f"{text!r} asks for {n + 1:,} output times (at most "
                                 f"{MAX_OUTPUT_TIMES:,}); use a longer step", where)
            times = [start + k * step for k in range(n + 1)]
            if stop - times[-1] > 1e-9 * step:
                times.append(stop)
            else:
                times[-1] = stop
        else:
            items = text.split(",")
            if not text or any(not s.strip() for s in items):
                raise ModelError(f"expected times, got {text!r}; {forms}", where)
            times = [_time(s, f"{where}[{i}]") for i, s in enumerate(items)]
    elif isinstance(value, Sequence) and not isinstance(value, bytes | bytearray):
        if len(value) > MAX_OUTPUT_TIMES:
            raise ModelError(f"at most {MAX_OUTPUT_TIMES:,} output times", where)
        times = [_time(v, f"{where}[{i}]") for i, v in enumerate(value)]
    else:
        try:  # a numpy array or a single number
            import numpy as np

            arr = np.atleast_1d(np.asarray(value, dtype=float))
        except (TypeError, ValueError):
            raise ModelError(f"expected output times, got {type(value).__name__}; {forms}",
                             where) from None
        times = [_time(float(v), f"{where}[{i}]") for i, v in enumerate(arr)]
    return check_t_out(times, where)


def check_t_out(times: Sequence[float], where: str,
                t_end: float | None = None) -> tuple[float, ...]:
    """``times`` (s) checked: at least one, finite, ≥ 0, strictly increasing and, with
    ``t_end``, not beyond it."""
    out = tuple(float(t) for t in times)
    if not out:
        raise ModelError("no output times given", where)
    for t in out:
        if not math.isfinite(t) or t < 0:
            raise ModelError(f"output times must be finite and >= 0 s, got {t!r}", where)
    for a, b in itertools.pairwise(out):
        if not b > a:
            raise ModelError(f"output times must increase strictly, got {a!r} then {b!r}",
                             where)
    if t_end is not None and out[-1] > t_end * (1 + 1e-12):
        raise ModelError(f"the last output time {out[-1]:g} s lies beyond t_end = "
                         f"{t_end:g} s; raise t_end or drop the later times", where)
    return out


def check_tolerances(rtol: float | None, atol: float | None, max_step: float | None,
                     where: str) -> None:
    """Refuse tolerances the integrator would not use as given (see the module
    docstring); ``None`` means not set."""
    if rtol is not None:
        if not (isinstance(rtol, int | float) and math.isfinite(rtol)) or rtol >= 1.0:
            raise ModelError(f"rtol must be a number in [{RTOL_MIN:.3g}, 1), got {rtol!r}",
                             where)
        if rtol < RTOL_MIN:
            raise ModelError(
                f"rtol = {rtol:.3g} is below {RTOL_MIN:.3g}, the smallest relative tolerance "
                "scipy's integrators honour (100 × machine epsilon; they would silently use "
                f"{RTOL_MIN:.3g}); give rtol >= {RTOL_MIN:.3g}", where)
    if atol is not None and not (isinstance(atol, int | float) and math.isfinite(atol)
                                 and atol >= 0):
        raise ModelError(f"atol must be a finite number >= 0, got {atol!r}", where)
    if max_step is not None and not (isinstance(max_step, int | float) and max_step > 0
                                     and not math.isnan(max_step)):
        raise ModelError(f"max_step must be > 0 s (or inf), got {max_step!r}", where)
