"""Measured travel curves: import, alignment and comparison with a simulation.

A measured curve is a CSV file with two columns, time and travel.  Units are taken
from the header, written ``t [ms]`` / ``travel [mm]`` (or ``t (ms)``), or given as
options; plain headers without units are read as SI (s, m or rad).  The curve is
aligned with the simulation at *release* (t = 0 of both) or at an *event* (the
measurement's t at which the event occurred is given, e.g. contact touch), and the
simulated channel is interpolated at the measured times: the RMS and the largest
difference are reported — how the paper compared its model with its experiment.
"""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from toggledyn.errors import ModelError
from toggledyn.model.units import to_si

if TYPE_CHECKING:
    from toggledyn.result import SimulationResult

_UNIT = re.compile(r"^\s*([^\[\(]*?)\s*[\[\(]\s*([^\]\)]+)\s*[\]\)]\s*$")


@dataclass(frozen=True)
class MeasuredCurve:
    """A measured curve in SI: ``t`` (s) and ``values`` (m or rad), with its source."""

    t: np.ndarray
    values: np.ndarray
    source: str = ""
    quantity: str = "length"


@dataclass(frozen=True)
class CurveComparison:
    """Simulated against measured, on the measured times inside the simulated span.

    ``t`` s (simulation time), ``measured``, ``simulated`` (SI), ``rms`` and ``max_abs``
    differences, ``t_at_max`` (s), ``shift`` (s, added to the measured times).
    """

    t: np.ndarray
    measured: np.ndarray
    simulated: np.ndarray
    rms: float
    max_abs: float
    t_at_max: float
    shift: float
    channel: str

    def as_dict(self) -> dict[str, Any]:
        return {"channel": self.channel, "samples": len(self.t), "rms": self.rms,
                "max_abs": self.max_abs, "t_at_max_s": self.t_at_max, "shift_s": self.shift}


def _unit_of(header: str) -> tuple[str, str | None]:
    m = _UNIT.match(header)
    return (m.group(1), m.group(2)) if m else (header.strip(), None)


def load_curve(path: str | Path, *, time_unit: str | None = None,
               value_unit: str | None = None, quantity: str = "length") -> MeasuredCurve:
    """Read a two-column CSV (time, travel); units from the header or the options.

    ``quantity``: ``"length"`` (travel) or ``"angle"``.  Raises :class:`ModelError` on a
    missing file, a bad header or unit, non-numeric rows or non-increasing time.
    """
    p = Path(path)
    where = f"measured curve {p.name}"
    try:
        text = p.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise ModelError(f"file {str(p)!r} not found", where) from None
    rows = [r for r in csv.reader(text.splitlines()) if r and not r[0].lstrip().startswith("#")]
    if len(rows) < 3:
        raise ModelError("needs a header row and at least two data rows", where)
    header, data = rows[0], rows[1:]
    if len(header) < 2:
        raise ModelError("needs two columns: time and travel", where)
    _, tu = _unit_of(header[0])
    _, vu = _unit_of(header[1])
    tu = time_unit or tu
    vu = value_unit or vu
    try:
        raw = np.array([[float(r[0]), float(r[1])] for r in data])
    except (ValueError, IndexError):
        raise ModelError("every data row must hold two numbers (time, travel)", where) from None
    kt = to_si(f"1 {tu}", "time", where + " time unit") if tu else 1.0
    kv = to_si(f"1 {vu}", quantity, where + " travel unit") if vu else 1.0
    t, v = raw[:, 0] * kt, raw[:, 1] * kv
    if np.any(np.diff(t) <= 0):
        raise ModelError("times must increase strictly", where)
    return MeasuredCurve(t, v, str(p), quantity)


def compare_curve(result: SimulationResult, curve: MeasuredCurve, channel: str, *,
                  align: str = "release", event_time_measured: float | None = None,
                  offset_values: bool = True) -> CurveComparison:
    """Compare the simulated ``channel`` with a measured curve.

    ``align``: ``"release"`` (both start at t = 0) or the name of an event of the result
    (e.g. ``"contact_touch"``); then ``event_time_measured`` (s) is when that event
    happened in the measurement.  ``offset_values``: compare travels from their first
    values (a measured travel usually starts at 0).
    """
    if channel not in result.channels and channel != "theta":
        raise ModelError(f"the result has no channel {channel!r}", "curve comparison")
    y = result["theta"] if channel == "theta" else result.channels[channel]
    shift = 0.0
    if align != "release":
        evs = [e for e in result.events if e.name == align or e.kind == align]
        if not evs:
            names = ", ".join(sorted({e.name for e in result.events})) or "none"
            raise ModelError(f"no event {align!r} in the result; events: {names}",
                             "curve comparison")
        if event_time_measured is None:
            raise ModelError("aligning at an event needs the event's time in the "
                             "measurement (event_time_measured)", "curve comparison")
        shift = evs[0].t - event_time_measured
    tm = curve.t + shift
    inside = (tm >= result.t[0]) & (tm <= result.t[-1])
    if inside.sum() < 2:
        raise ModelError("the measured and simulated curves do not overlap in time",
                         "curve comparison")
    tm = tm[inside]
    meas = curve.values[inside]
    sim = np.interp(tm, result.t, y)
    if offset_values:
        meas = meas - curve.values[0]
        sim = sim - y[0]
    diff = sim - meas
    k = int(np.argmax(np.abs(diff)))
    return CurveComparison(tm, meas, sim, float(math.sqrt(np.mean(diff**2))),
                           float(abs(diff[k])), float(tm[k]), shift, channel)
