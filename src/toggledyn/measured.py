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


def _unit_of(header: str, where: str) -> tuple[str, str | None]:
    """(name, unit or None) of a header cell ``name [unit]`` or ``name (unit)``."""
    m = _UNIT.match(header)
    if m:
        return m.group(1), m.group(2).strip()
    if any(c in header for c in "[]()"):
        raise ModelError(f"cannot read the unit in the header cell {header[:60]!r}; write "
                         "e.g. 't [ms]' or 'travel (mm)'", where)
    return header.strip(), None


def load_curve(path: str | Path, *, time_unit: str | None = None,
               value_unit: str | None = None, quantity: str = "length") -> MeasuredCurve:
    """Read a two-column CSV (time, travel); units from the header or the options.

    ``quantity``: ``"length"`` (travel) or ``"angle"``.  Raises :class:`ModelError` on a
    missing or unreadable file, a bad header or unit, a row that is not two plain numbers
    (naming its line and column), non-finite or implausible values and times that do not
    increase strictly (naming the line).
    """
    from toggledyn.model.loader import read_text_file
    from toggledyn.model.units import check_range, plain_number, shown

    if quantity not in ("length", "angle"):
        raise ModelError(f"quantity must be 'length' or 'angle', got {shown(quantity)}",
                         "measured curve")
    p = Path(path)
    where = f"measured curve {shown(p.name, 80)[1:-1]}"
    text = read_text_file(p, "measured curve", encoding="utf-8-sig")
    try:
        lines = [(n, r) for n, r in enumerate(csv.reader(text.splitlines()), start=1)
                 if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#")]
    except csv.Error as exc:
        raise ModelError(f"not a readable CSV file ({exc})", where) from None
    if len(lines) < 3:
        raise ModelError("needs a header row and at least two data rows", where)
    (_, header), data = lines[0], lines[1:]
    if len(header) != 2:
        raise ModelError(f"needs two columns, time and travel; the header has {len(header)}: "
                         f"{shown(header)}", where + " header")
    _, tu = _unit_of(header[0], where + " header")
    _, vu = _unit_of(header[1], where + " header")
    tu = time_unit or tu
    vu = value_unit or vu
    kt = to_si(f"1 {tu}", "time", where + " header, time unit") if tu else 1.0
    kv = to_si(f"1 {vu}", quantity, where + " header, travel unit") if vu else 1.0
    raw = np.empty((len(data), 2))
    columns = ("time", "travel")
    for i, (line, row) in enumerate(data):
        if len(row) != 2:
            raise ModelError(f"line {line} has {len(row)} columns, expected 2 (time, travel): "
                             f"{shown(row)}", where)
        for c, cell in enumerate(row):
            w = f"{where} line {line} column {c + 1} ({columns[c]})"
            magnitude = plain_number(cell)
            if magnitude is None:
                raise ModelError("every data row must hold two numbers, plain decimals "
                                 "(time, travel; units go in the header, e.g. 't [ms]'), got "
                                 f"{shown(cell)}", w)
            raw[i, c] = check_range(magnitude * (kt if c == 0 else kv),
                                    "time" if c == 0 else quantity, w, cell)
    t, v = raw[:, 0], raw[:, 1]
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise ModelError(f"times must increase strictly: line {data[k][0]} has t = "
                         f"{t[k]:.6g} s after {t[k - 1]:.6g} s", where)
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
    # a measured sample that the shift's round-off puts a hair outside the run still
    # counts (1e-9 of the run's span): alignment must not drop the curve's first point
    eps = 1e-9 * float(result.t[-1] - result.t[0])
    inside = (tm >= result.t[0] - eps) & (tm <= result.t[-1] + eps)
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
