"""Identifying model parameters from measured curves: the study kind ``fit``.

A fit study names a model, one or more ``[[measured]]`` curves (motion-analyser travel
curves: time and travel in a CSV file, :func:`toggledyn.measured.load_curve`) and the
``[[parameters]]`` to estimate (model paths or pseudo-variables, with bounds).  The
parameters are estimated by weighted least squares on the residuals at the measured
times, ``r = √w · (simulated − measured)``, with :func:`scipy.optimize.least_squares`
(trust-region reflective, within the bounds), started from the model's values or
from a differential-evolution search over the bounds.  At the optimum the Jacobian J
(finite differences, its designs evaluated as one batch) gives the covariance
``s² (JᵀJ)⁻¹`` with the residual variance ``s² = Σr² / (m − p)``, the standard errors,
95 % intervals (Student t with m − p degrees of freedom), the correlation matrix and
an identifiability verdict per parameter.

Each design (a parameter vector) is one evaluation of the study: its residuals are its
responses (``c.i`` = curve c, sample i), so fits stream into the study file and resume
like every other kind.  The simulated channel comes from the kernel's own trajectory
where the tabulated engine runs the operation (:func:`toggledyn.dynamics.trajectory
.channels_at`, provider ``"table"``: milliseconds per design), else from the exact
engine's :class:`~toggledyn.result.SimulationResult` (provider ``"exact"``); which one,
and why, is decided when the study is loaded (:func:`toggledyn.dynamics.engine.refusal`)
and reported.

Units: SI inside (s, m, rad, N); parameters are shown in their declared ``unit``.
"""

from __future__ import annotations

import contextlib
import hashlib
import math
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from toggledyn.errors import ModelError
from toggledyn.model.elements import Mechanism
from toggledyn.model.units import SI_UNITS

if TYPE_CHECKING:
    from toggledyn.design.study import Record, Study, Variable, _Session

#: keys of a ``[[measured]]`` entry
MEASURED_KEYS = {"file", "channel", "operation", "align", "event_time", "weight", "t_min",
                 "t_max", "set", "offset", "time_unit", "value_unit", "quantity", "name"}
#: keys of the ``[fit]`` table
#: how close (in each parameter's range, 0–1) to a bound the optimizer's last iterate
#: may stop and still be the bound, when the gradient pushes it outwards
BOUND_SNAP = 1e-6

FIT_KEYS = {"global", "maxiter", "popsize", "seed", "max_nfev", "ftol", "xtol", "gtol",
            "fd_step", "fd_scheme", "corr_limit", "rse_limit", "profile_points",
            "profile_span", "model_out", "confidence"}
#: channels the tables hold as splines of an assembly's coordinate (pure geometry)
_GEOMETRIC = ("body", "point", "joint")
#: the tolerance of a fit's simulations unless [simulation] rtol says otherwise: tight,
#: so that finite-difference Jacobians see the parameters, not the step-size control
FIT_RTOL = 1e-8
#: a residual standing in for a design whose simulation failed (× the curve's range)
_PENALTY = 10.0
#: records the kernel starts with when it keeps its trajectory (grown as needed)
_RECORDS = 4096


# =============================================================================== definitions
@dataclass(frozen=True, eq=False)
class MeasuredSpec:
    """One ``[[measured]]`` curve, checked (SI).

    ``t``, ``values``: the samples inside the time window (measurement time, s; m or
    rad); ``channel`` as written (``pole:NAME`` or a model channel), ``model_channel``
    the model channel simulated, ``pole``/``kind`` the breaker pole and the operation's
    kind for a pole travel; ``align`` ``"release"`` or an event name (kind or name of
    an event of the run) with its measured time ``event_time`` (s); ``weight`` the
    factor on the squared residuals; ``fixed`` this curve's own overrides (``set``);
    ``offset``: the curves may differ by a constant (an unknown zero of the
    transducer), eliminated per design as the shift that fits best — the mean of
    measured − simulated — which costs the fit one degree of freedom;
    ``provider``: ``"table"`` or ``"exact"``, ``why`` the reason for ``"exact"``.
    """

    name: str
    file: str
    sha256: str
    channel: str
    model_channel: str
    pole: str | None
    kind: str | None
    operation: str
    align: str
    event_time: float | None
    weight: float
    t_min: float | None
    t_max: float | None
    fixed: tuple[tuple[str, float], ...]
    offset: bool
    quantity: str
    t: np.ndarray
    values: np.ndarray
    provider: str
    why: str = ""

    @property
    def label(self) -> str:
        return f"{self.name} ({self.channel})"

    def as_dict(self) -> dict[str, Any]:
        """What the study definition (and its hash) records of the curve."""
        return {"name": self.name, "file": self.file, "sha256": self.sha256,
                "channel": self.channel, "model_channel": self.model_channel,
                "operation": self.operation, "align": self.align,
                "event_time": self.event_time, "weight": self.weight, "t_min": self.t_min,
                "t_max": self.t_max, "set": dict(self.fixed), "offset": self.offset,
                "samples": len(self.t), "provider": self.provider, "why": self.why}


def _curve_group(c: MeasuredSpec) -> tuple[str, tuple[tuple[str, float], ...]]:
    return (c.operation, c.fixed)


def fit_config(data: Mapping[str, Any], base_dir: Path, variables: Sequence[Variable],
               mech: Mechanism, simulation: Mapping[str, Any], ev: Mapping[str, Any],
               operation: str | None, where: str) -> dict[str, Any]:
    """Check the ``[[measured]]`` curves and the ``[fit]`` table of a fit study; returns
    the study's config (``docs/studies.md``, kind ``fit``)."""
    from toggledyn.design.study import StudyError, _choice, _float, _int, _keys

    if data.get("responses"):
        raise StudyError("a fit study computes the residuals against its [[measured]] curves, "
                         "not responses; remove responses (or run a sweep at the fitted "
                         "values)", f"{where}: responses")
    t = data.get("fit", {})
    w = f"{where}: [fit]"
    _keys(t, FIT_KEYS, w)
    glob = _choice(t.get("global", "none"), ("none", "differential_evolution"),
                   f"{w}.global")
    cfg: dict[str, Any] = {
        "global": glob,
        "maxiter": _int(t.get("maxiter", 20), f"{w}.maxiter"),
        "popsize": _int(t.get("popsize", 8), f"{w}.popsize"),
        "seed": _int(t.get("seed", 0), f"{w}.seed", 0),
        "max_nfev": _int(t.get("max_nfev", 100), f"{w}.max_nfev"),
        "ftol": _float(t.get("ftol", 1e-10), f"{w}.ftol"),
        "xtol": _float(t.get("xtol", 1e-10), f"{w}.xtol"),
        "gtol": _float(t.get("gtol", 1e-10), f"{w}.gtol"),
        "fd_step": _float(t.get("fd_step", 1e-4), f"{w}.fd_step"),
        "fd_scheme": _choice(t.get("fd_scheme", "central"), ("central", "forward"),
                             f"{w}.fd_scheme"),
        "corr_limit": _float(t.get("corr_limit", 0.95), f"{w}.corr_limit"),
        "rse_limit": _float(t.get("rse_limit", 0.5), f"{w}.rse_limit"),
        "profile_points": _int(t.get("profile_points", 9), f"{w}.profile_points", 0, 101),
        "profile_span": _float(t.get("profile_span", 3.0), f"{w}.profile_span"),
        "confidence": _float(t.get("confidence", 0.95), f"{w}.confidence"),
        "model_out": t.get("model_out"),
    }
    for key in ("ftol", "xtol", "gtol"):
        if not 0 < cfg[key] < 1:
            raise StudyError(f"{key} must lie in (0, 1)", f"{w}.{key}")
    if not 0 < cfg["fd_step"] < 0.1:
        raise StudyError("fd_step (a share of each parameter's range) must lie in (0, 0.1)",
                         f"{w}.fd_step")
    if not 0 < cfg["corr_limit"] < 1:
        raise StudyError("corr_limit must lie in (0, 1)", f"{w}.corr_limit")
    if not cfg["rse_limit"] > 0:
        raise StudyError("rse_limit must be > 0", f"{w}.rse_limit")
    if not 0 < cfg["confidence"] < 1:
        raise StudyError("confidence must lie in (0, 1)", f"{w}.confidence")
    if not cfg["profile_span"] > 0:
        raise StudyError("profile_span (standard errors either side) must be > 0",
                         f"{w}.profile_span")
    if cfg["profile_points"] == 1:
        raise StudyError("profile_points must be 0 (no profiles) or at least 2",
                         f"{w}.profile_points")
    mo = cfg["model_out"]
    if mo is not None and not isinstance(mo, str):
        raise StudyError("expected a file name (or \"\" for none)", f"{w}.model_out")
    if mo:
        cfg["model_out"] = str(base_dir / mo)

    raw = data.get("measured")
    if not isinstance(raw, list) or not raw:
        raise StudyError("a fit study needs at least one [[measured]] curve (file, channel)",
                         where)
    curves = [_measured(item, k, base_dir, mech, simulation, ev, operation,
                        f"{where}: measured[{k}]") for k, item in enumerate(raw)]
    names = [c.name for c in curves]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise StudyError(f"curve name(s) {', '.join(dup)} given twice; give each [[measured]] "
                         "a name of its own", f"{where}: measured")
    m = sum(len(c.t) for c in curves)
    if m <= len(variables):
        raise StudyError(f"{m} measured samples cannot determine {len(variables)} parameters: "
                         "give more samples than parameters", f"{where}: measured")
    cfg["measured"] = tuple(curves)
    return cfg


def _measured(item: Any, k: int, base_dir: Path, mech: Mechanism,
              simulation: Mapping[str, Any], ev: Mapping[str, Any], operation: str | None,
              where: str) -> MeasuredSpec:
    from toggledyn.design.execute import apply_design
    from toggledyn.design.study import StudyError, _bool, _float, _keys, _quantity, set_values
    from toggledyn.dynamics.engine import refusal
    from toggledyn.measured import load_curve
    from toggledyn.model.channels import parse_output

    _keys(item, MEASURED_KEYS, where, ("file", "channel"))
    f = item["file"]
    if not isinstance(f, str) or not f:
        raise StudyError("expected the file name of a CSV curve (time, travel)", f"{where}.file")
    p = base_dir / f
    if not p.is_file():
        from toggledyn.examples import bundled_curve

        p = bundled_curve(f) or p
    name = item.get("name", Path(f).stem)
    if not isinstance(name, str) or not name:
        raise StudyError("expected a text", f"{where}.name")
    w = f"{where} ({name})"
    op_name = item.get("operation", operation)
    if op_name is not None and not isinstance(op_name, str):
        raise StudyError("expected an operation name", f"{w}.operation")
    try:
        op = mech.operation(op_name) if op_name else mech.operations[0]
    except ModelError as exc:
        raise StudyError(str(exc), f"{w}.operation") from None
    ch = item["channel"]
    if not isinstance(ch, str) or not ch:
        raise StudyError("expected a model channel (e.g. 'body.rocker.angle') or a pole "
                         "travel 'pole:NAME'", f"{w}.channel")
    pole = kind = None
    if ch.startswith("pole:"):
        br = mech.breaker
        pname = ch[len("pole:"):]
        if br is None:
            raise StudyError("pole travel needs a model with a [breaker] table; give a model "
                             "channel instead", f"{w}.channel")
        poles = {pp.name: pp for pp in br.poles}
        if pname not in poles:
            raise StudyError(f"no pole {pname!r}; the poles are {', '.join(poles)}",
                             f"{w}.channel")
        kind = br.kind_of(op.name)
        if kind is None:
            raise StudyError(f"operation {op.name!r} is neither the breaker's closing nor its "
                             "opening, so a pole travel has no direction; give a model "
                             "channel", f"{w}.channel")
        pole = pname
        model_channel = poles[pname].travel
    else:
        model_channel = ch
    try:
        parsed = parse_output(mech, model_channel, f"{w}.channel")
    except ModelError as exc:
        raise StudyError(str(exc).split(": ", 1)[-1], f"{w}.channel") from None
    if parsed.kind == "omega" or (parsed.kind == "spring" and parsed.args[1] != "length"):
        raise StudyError(f"{model_channel!r} is not a position: a measured curve is a travel "
                         "(length or angle) — body.NAME.angle|x|y, point.BODY.P.x|y, "
                         "joint.NAME.coordinate, spring.NAME.length, theta or pole:NAME",
                         f"{w}.channel")
    quantity = item.get("quantity")
    if quantity is None:
        quantity = "length" if pole is not None else _quantity_of(mech, parsed)
    if quantity not in ("length", "angle"):
        raise StudyError(f"quantity must be 'length' or 'angle', got {quantity!r}",
                         f"{w}.quantity")
    for key in ("time_unit", "value_unit"):
        if key in item and not isinstance(item[key], str):
            raise StudyError("expected a unit such as 'ms' or 'mm'", f"{w}.{key}")
    try:
        curve = load_curve(p, time_unit=item.get("time_unit"), value_unit=item.get("value_unit"),
                           quantity=quantity)
    except ModelError as exc:
        raise StudyError(f"{exc} (looked for {p})", f"{w}.file") from None
    sha = hashlib.sha256(p.read_bytes()).hexdigest()
    align = item.get("align", "release")
    if not isinstance(align, str) or not align:
        raise StudyError("expected 'release' or the name of an event (e.g. 'touch', 'fixed1')",
                         f"{w}.align")
    event_time = None
    if align != "release":
        if "event_time" not in item:
            raise StudyError(f"aligning at event {align!r} needs event_time: when it happened "
                             "in the measurement (e.g. \"17.1 ms\")", w)
        event_time = _quantity(item["event_time"], "time", f"{w}.event_time")
    elif "event_time" in item:
        raise StudyError("event_time applies to align = EVENT only (at release both curves "
                         "start at t = 0)", f"{w}.event_time")
    weight = _float(item.get("weight", 1.0), f"{w}.weight")
    if not weight > 0:
        raise StudyError("weight must be > 0", f"{w}.weight")
    t_min = _quantity(item["t_min"], "time", f"{w}.t_min") if "t_min" in item else None
    t_max = _quantity(item["t_max"], "time", f"{w}.t_max") if "t_max" in item else None
    keep = np.ones(len(curve.t), bool)
    if t_min is not None:
        keep &= curve.t >= t_min
    if t_max is not None:
        keep &= curve.t <= t_max
    if t_min is not None and t_max is not None and not t_min < t_max:
        raise StudyError(f"t_min {t_min:g} s must be below t_max {t_max:g} s", w)
    if keep.sum() < 2:
        raise StudyError(f"the window [t_min, t_max] keeps {int(keep.sum())} of the "
                         f"{len(curve.t)} samples of {p.name} (measured from "
                         f"{curve.t[0]:.6g} s to {curve.t[-1]:.6g} s); widen it", w)
    fixed = set_values(item.get("set", {}), mech, f"{w}.set")
    if fixed:
        try:
            apply_design(mech, fixed, closing_mode=ev["closing_mode"],
                         relaxation_mode=ev["relaxation_mode"],
                         closing_springs=ev["closing_springs"])
        except ModelError as exc:
            raise StudyError(f"the model is invalid with this curve's set: {exc}", w) from None
    offset = _bool(item.get("offset", pole is None), f"{w}.offset")
    # the provider, declared here: the tables where the tabulated engine runs the
    # operation and the channel is geometry, else the exact engine
    engine = simulation.get("engine", "auto")
    why = ""
    if engine == "coupled":
        why = "engine = 'coupled' in [simulation]"
    else:
        why = refusal(mech, op, friction=simulation.get("friction", "coupled"),
                      method="DOP853" if simulation.get("method", "adaptive") == "adaptive"
                      else "RK4") or ""
        if not why and parsed.kind not in (*_GEOMETRIC, "theta"):
            why = (f"channel {model_channel!r} is not a position (the tables hold positions "
                   "of an assembly's coordinate)")
        if why and engine == "tabulated":
            raise StudyError(f"the tabulated engine cannot provide this curve: {why}; set "
                             "engine = 'auto' or 'coupled' in [simulation]", w)
    provider = "exact" if why else "table"
    return MeasuredSpec(name, f, sha, ch, model_channel, pole, kind, op.name, align,
                        event_time, weight, t_min, t_max, tuple(sorted(fixed.items())),
                        offset, quantity, curve.t[keep].copy(), curve.values[keep].copy(),
                        provider, why)


def _quantity_of(mech: Mechanism, ch: Any) -> str:
    """``"angle"`` or ``"length"``: what a channel measures."""
    from toggledyn.model.elements import Prismatic

    if ch.kind == "theta":
        return "length" if isinstance(mech.joint(mech.operations[0].coordinate), Prismatic) \
            else "angle"
    if ch.kind == "body":
        return "angle" if ch.args[1] == "angle" else "length"
    if ch.kind == "joint":
        return "length" if isinstance(mech.joint(ch.args[0]), Prismatic) else "angle"
    return "length"


# =============================================================================== evaluation
@dataclass(frozen=True)
class FitEvaluator:
    """The evaluator of a fit study: design (parameter → SI value) → residuals
    ``{"c.i": √w (simulated − measured)}`` of every curve c at its samples i.

    Curves with the same operation and overrides share one simulation.  Carries the
    model's text (it pickles small, for worker processes and Dask)."""

    model_text: str
    model_name: str
    options: tuple[tuple[str, Any], ...]
    fixed: tuple[tuple[str, float], ...]
    closing_mode: str
    relaxation_mode: str
    closing_springs: tuple[str, ...] | None
    curves: tuple[MeasuredSpec, ...]

    def mechanism(self, design: Mapping[str, float],
                  own: Sequence[tuple[str, float]] = ()) -> Mechanism:
        """The model variant: the study's [set], the curve's set, then the design."""
        from toggledyn.design.execute import apply_design, cached_model

        full = dict(self.fixed)
        full.update(own)
        full.update(design)
        return apply_design(cached_model(self.model_text, self.model_name), full,
                            closing_mode=self.closing_mode,
                            relaxation_mode=self.relaxation_mode,
                            closing_springs=self.closing_springs)

    def _opts(self) -> dict[str, Any]:
        opts = dict(self.options)
        opts.pop("engine", None)
        if opts.get("rtol") is None:
            opts["rtol"] = FIT_RTOL
        return opts

    def _channels(self, op: str) -> tuple[str, ...]:
        return tuple(sorted({c.model_channel for c in self.curves if c.operation == op
                             and c.provider == "table" and c.model_channel != "theta"}))

    def prepare(self) -> None:
        """Build the tables (and load the kernel) before worker processes fork."""
        from toggledyn.design.execute import cached_model
        from toggledyn.design.fast import tabulated_for
        from toggledyn.dynamics.tabulated import TabulationError

        base = cached_model(self.model_text, self.model_name)
        for op in sorted({c.operation for c in self.curves if c.provider == "table"}):
            with contextlib.suppress(TabulationError):  # each design says so when it runs
                tabulated_for(base, op, friction=self._opts().get("friction", "coupled"),
                              text=self.model_text, channels=self._channels(op))

    def __call__(self, design: Mapping[str, float]) -> dict[str, float]:
        return self.evaluate_with_engine(design)[0]

    def simulate(self, design: Mapping[str, float]
                 ) -> tuple[list[np.ndarray], list[np.ndarray], str]:
        """Simulated values of every curve at its measured samples (SI, offsets
        applied), the measured values compared with them, and the engine label(s)."""
        groups: dict[tuple, list[int]] = {}
        for i, c in enumerate(self.curves):
            groups.setdefault(_curve_group(c), []).append(i)
        sims: list[np.ndarray] = [np.empty(0)] * len(self.curves)
        meas: list[np.ndarray] = [np.empty(0)] * len(self.curves)
        labels: list[str] = []
        for (op, own), idx in groups.items():
            mech = self.mechanism(design, own)
            motion = self._motion(mech, op, [self.curves[i] for i in idx])
            if motion.label not in labels:
                labels.append(motion.label)
            for i in idx:
                sims[i], meas[i] = motion.curve(self.curves[i])
        return sims, meas, ",".join(labels)

    def evaluate_with_engine(self, design: Mapping[str, float]
                             ) -> tuple[dict[str, float], str]:
        """The residuals of ``design`` and the engine label (``"tabulated"``,
        ``"tabulated:geometry"``, ``"tabulated:wide"``, ``"tabulated:periodic"``,
        ``"exact"`` or ``"exact:fallback(reason)"``)."""
        sims, meas, label = self.simulate(design)
        out: dict[str, float] = {}
        for i, c in enumerate(self.curves):
            r = math.sqrt(c.weight) * (sims[i] - meas[i])
            out.update({f"{i}.{j}": float(v) for j, v in enumerate(r)})
        out["fallback"] = 1.0 if "fallback" in label else 0.0  # kept with the design
        return out, label

    def _motion(self, mech: Mechanism, op: str, curves: Sequence[MeasuredSpec]) -> _Motion:
        from toggledyn.design.execute import cached_model
        from toggledyn.design.fast import tabulated_motion

        opts = self._opts()
        why = ""
        if all(c.provider == "table" for c in curves):
            tab, run, label = tabulated_motion(
                mech, op, opts, text=self.model_text,
                base=cached_model(self.model_text, self.model_name), record=_RECORDS,
                channels=self._channels(op))
            if run is not None:
                return _TableMotion(tab, run, label, op)
            why = label
        else:
            why = next(c.why for c in curves if c.provider != "table")
        return _ExactMotion(mech, op, opts, max(len(c.t) for c in curves),
                            "exact" if not why or any(c.provider != "table" for c in curves)
                            else f"exact:fallback({why})")


class _Motion(ABC):
    """One simulated operation; :meth:`curve` reads a measured curve's channel off it
    (the table provider's :class:`_TableMotion` or the exact :class:`_ExactMotion`)."""

    label: str
    op: str
    t_final: float
    status: str

    @abstractmethod
    def event_time(self, name: str) -> float:
        """The time (s) of the first event of kind or name ``name``."""

    @abstractmethod
    def values(self, channel: str, t: np.ndarray) -> np.ndarray:
        """The channel's values (SI) at the times ``t`` (s)."""

    def curve(self, c: MeasuredSpec) -> tuple[np.ndarray, np.ndarray]:
        """(simulated, measured) at the curve's samples: aligned, the pole travel
        formed, offsets applied (SI)."""
        shift = 0.0
        if c.align != "release":
            shift = self.event_time(c.align) - float(c.event_time)  # type: ignore[arg-type]
        ts = c.t + shift
        where = f"measured curve {c.name} ({c.file})"
        eps = 1e-9 * max(self.t_final, 1e-9)
        inside = (ts >= -eps) & (ts <= self.t_final + eps)
        if inside.sum() < 2:
            raise ModelError(
                f"the measured curve (aligned at {c.align}: {ts[0]:.6g} s to {ts[-1]:.6g} s of "
                f"simulation time) does not overlap the simulation (0 to {self.t_final:.6g} s); "
                "check the time unit in its header, align / event_time, or the window "
                "t_min / t_max", where)
        if ts[-1] > self.t_final + eps and self.status not in ("rest", "stuck", "stalled",
                                                               "stop"):
            raise ModelError(
                f"the measured curve runs to {ts[-1]:.6g} s of simulation time but the "
                f"simulation ends at {self.t_final:.6g} s (status {self.status}); raise t_end "
                "in [simulation] or the operation, or end the curve earlier with t_max", where)
        x = self.values(c.model_channel, np.concatenate([[0.0], ts]))
        if c.pole is not None:
            from toggledyn.breaker.results import pole_travel

            x = pole_travel(x, x_open=float(x[0]), x_start=float(x[0]),
                            kind=c.kind)  # type: ignore[arg-type]
        sim, meas = x[1:], c.values
        if c.offset:  # the constant shift between the curves that fits best
            sim = sim + float(np.mean(meas - sim))
        return sim, meas


class _TableMotion(_Motion):
    def __init__(self, tab: Any, run: Any, label: str, op: str) -> None:
        self.tab, self.run, self.label, self.op = tab, run, label, op
        self.t_final, self.status = float(run.t_final), str(run.status)

    def event_time(self, name: str) -> float:
        evs = [e for e in self.run.events if e[0] != "mark" and (e[1] == name or e[0] == name)]
        if not evs:
            names = sorted({e[1] or e[0] for e in self.run.events if e[0] != "mark"})
            raise ModelError(f"no event {name!r} in the simulated operation {self.op}; events: "
                             f"{', '.join(names) or 'none'}", "fit: align")
        return float(evs[0][2])

    def values(self, channel: str, t: np.ndarray) -> np.ndarray:
        from toggledyn.dynamics.trajectory import channels_at

        return channels_at(self.tab, self.run, [channel], t)[0]


class _ExactMotion(_Motion):
    def __init__(self, mech: Mechanism, op: str, opts: Mapping[str, Any], samples: int,
                 label: str) -> None:
        import toggledyn as td
        from toggledyn.design.responses import _integrator

        integ = _integrator(opts)
        if isinstance(integ, td.Adaptive):
            integ = replace(integ, n_out=int(min(20001, max(801, 4 * samples))))
        t_end = opts.get("t_end")
        self.res = td.simulate(mech, op, integrator=integ,
                               friction=opts.get("friction", "coupled"),
                               t_end=None if t_end is None else float(t_end), engine="coupled")
        self.label, self.op = label, op
        self.t_final, self.status = float(self.res.t[-1]), str(self.res.status)

    def event_time(self, name: str) -> float:
        evs = [e for e in self.res.events if e.name == name or e.kind == name]
        if not evs:
            names = ", ".join(sorted({e.name for e in self.res.events})) or "none"
            raise ModelError(f"no event {name!r} in the simulated operation {self.op}; events: "
                             f"{names}", "fit: align")
        return float(evs[0].t)

    def values(self, channel: str, t: np.ndarray) -> np.ndarray:
        res = self.res
        try:
            y = res[channel]
        except KeyError:
            raise ModelError(f"the simulation of operation {self.op} records no channel "
                             f"{channel!r}; it records {', '.join(sorted(res.channels))}",
                             "fit: channel") from None
        return np.interp(t, res.t, y)


def fit_evaluator(study: Study) -> FitEvaluator:
    """The evaluator of fit study ``study``."""
    return FitEvaluator(study.model_text, study.model_path.stem,
                        tuple(sorted(study.simulation.items())),
                        tuple(sorted(study.fixed.items())), study.closing_mode,
                        study.relaxation_mode, study.closing_springs,
                        study.config["measured"])


# =============================================================================== statistics
def linearized_statistics(J: np.ndarray, r: np.ndarray, x: np.ndarray, *,
                          names: Sequence[str] | None = None, confidence: float = 0.95,
                          corr_limit: float = 0.95, rse_limit: float = 0.5,
                          nuisance: int = 0) -> dict[str, Any]:
    """Parameter statistics of a least-squares fit from the Jacobian ``J`` (m × p, of
    the residuals with respect to the parameters in SI) and the residuals ``r`` at the
    optimum ``x``: residual variance s² = Σr²/(m − p − ``nuisance``; the nuisance
    parameters eliminated inside the residuals, such as fitted offsets), covariance
    s²(JᵀJ)⁻¹ (by the
    SVD; a Jacobian of lower rank than p has no covariance in its null space, reported
    as infinite standard errors), standard errors, intervals x ± t·se with Student's t
    at ``confidence`` and m − p degrees of freedom, the correlation matrix and per
    parameter the identifiability verdict (|correlation| > ``corr_limit`` with another
    parameter, relative standard error > ``rse_limit``, or a rank-deficient Jacobian)."""
    from scipy import stats

    m, p = J.shape
    names = list(names) if names is not None else [f"parameter {i}" for i in range(p)]
    dof = max(m - p - int(nuisance), 1)
    s2 = float(r @ r) / dof
    _, sv, Vt = np.linalg.svd(J, full_matrices=False)
    tol = max(m, p) * np.finfo(float).eps * (sv[0] if sv.size else 0.0)
    rank = int(np.sum(sv > tol))
    inv = np.where(sv > tol, 1.0 / np.where(sv > tol, sv, 1.0) ** 2, 0.0)
    cov = (Vt.T * inv) @ Vt * s2
    null = Vt[rank:]  # directions the data do not see
    in_null = np.zeros(p, bool)
    if null.size:
        in_null = np.any(np.abs(null) > 1e-6, axis=0)
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    se = np.where(in_null, np.inf, se)
    with np.errstate(invalid="ignore", divide="ignore"):
        denom = np.outer(np.sqrt(np.diag(cov)), np.sqrt(np.diag(cov)))
        corr = np.where(denom > 0, cov / np.where(denom > 0, denom, 1.0), np.nan)
    if null.size:  # parameters sharing a null direction move together: |corr| = 1
        for v in null:
            idx = np.flatnonzero(np.abs(v) > 1e-6)
            for a in idx:
                for b in idx:
                    if a != b:
                        corr[a, b] = float(np.sign(v[a] * v[b]))
    np.fill_diagonal(corr, 1.0)
    tq = float(stats.t.ppf(0.5 + confidence / 2.0, dof))
    verdicts = []
    for i in range(p):
        reasons = []
        if in_null[i]:
            reasons.append("the Jacobian is rank-deficient in it (the data cannot separate "
                           "it from the others)")
        others = [(abs(corr[i, j]), j) for j in range(p) if j != i and np.isfinite(corr[i, j])]
        worst = max(others, default=(0.0, -1))
        if worst[0] > corr_limit:
            reasons.append(f"|correlation| {worst[0]:.4f} with {names[worst[1]]}")
        rel = se[i] / abs(x[i]) if x[i] != 0 else math.inf
        if rel > rse_limit:
            reasons.append(f"relative standard error {rel:.3g} > {rse_limit:g}")
        verdicts.append(reasons)
    return {"s2": s2, "dof": dof, "rank": rank, "singular_values": sv.tolist(),
            "cov": cov, "se": se, "corr": corr, "t_quantile": tq,
            "lower": x - tq * se, "upper": x + tq * se, "reasons": verdicts}


# =============================================================================== running
def run_fit(sess: _Session) -> tuple[list[Record], dict[str, Any]]:
    """The fit study's driver (``run_study`` dispatches here)."""
    from scipy import optimize as so

    from toggledyn.design.study import StudyError, _round, fd_pairs

    study = sess.study
    cfg = study.config
    curves: tuple[MeasuredSpec, ...] = cfg["measured"]
    vs = study.variables
    n = len(vs)
    lo = np.array([v.lower for v in vs], float)
    hi = np.array([v.upper for v in vs], float)
    span = hi - lo
    keys = [f"{i}.{j}" for i, c in enumerate(curves) for j in range(len(c.t))]
    m = len(keys)
    ranges = np.concatenate([np.full(len(c.t), math.sqrt(c.weight) * max(
        float(np.ptp(c.values)), 1e-12)) for c in curves])

    def design(u: np.ndarray) -> dict[str, float]:
        x = lo + np.clip(u, 0.0, 1.0) * span
        return {v.path: _round(x[j]) for j, v in enumerate(vs)}

    def records(us: Sequence[np.ndarray]) -> list[Record]:
        ds = [design(u) for u in us]
        return sess.evaluate([({"x": list(d.values())}, None, d) for d in ds])

    def resid(rec: Record) -> np.ndarray:
        if not rec.ok:
            return _PENALTY * ranges
        return np.array([rec.responses.get(k, math.nan) for k in keys])

    u0 = np.array([(v.start - v.lower) / (v.upper - v.lower) for v in vs])  # type: ignore[operator]
    rec0 = records([u0])[0]
    if not rec0.ok:
        raise StudyError(f"the start design cannot be evaluated: {rec0.error}",
                         study.name)
    r0 = resid(rec0)
    if not np.all(np.isfinite(r0)):
        raise StudyError("the start design gives undefined residuals", study.name)
    history: list[dict[str, Any]] = []

    def note(rec: Record, r: np.ndarray, stage: str) -> None:
        history.append({"evaluation": len(sess.order), "stage": stage,
                        "cost": 0.5 * float(r @ r), "inputs": dict(rec.inputs)})

    note(rec0, r0, "start")
    u_start = u0
    de_summary = None
    if cfg["global"] == "differential_evolution":
        def cost_batch(U: np.ndarray) -> np.ndarray:
            U = np.asarray(U, float)
            cols = [U] if U.ndim == 1 else [U[:, s] for s in range(U.shape[1])]
            recs = records(cols)
            vals = np.array([0.5 * float(resid(r) @ resid(r)) for r in recs])
            return vals if U.ndim > 1 else vals[0]

        de = so.differential_evolution(
            cost_batch, [(0.0, 1.0)] * n, vectorized=True, updating="deferred",
            seed=cfg["seed"], maxiter=cfg["maxiter"], popsize=cfg["popsize"], tol=1e-8,
            polish=False, init="latinhypercube", x0=u0)
        u_start = np.asarray(de.x, float)
        de_summary = {"message": str(de.message), "nit": int(de.nit), "nfev": int(de.nfev),
                      "cost": float(de.fun), "inputs": design(u_start)}
        rec_de = records([u_start])[0]
        note(rec_de, resid(rec_de), "global")
    h = cfg["fd_step"]
    central = cfg["fd_scheme"] == "central"

    def fun(u: np.ndarray) -> np.ndarray:
        rec = records([np.asarray(u, float)])[0]
        r = resid(rec)
        note(rec, r, "local")
        return r

    def jac(u: np.ndarray) -> np.ndarray:
        u = np.clip(np.asarray(u, float), 0.0, 1.0)
        pairs = fd_pairs(u, h, central)
        recs = records([p for pair in pairs for p in pair])
        J = np.empty((m, n))
        for j, (a, b) in enumerate(pairs):
            step = b[j] - a[j]
            J[:, j] = (resid(recs[2 * j + 1]) - resid(recs[2 * j])) / step
        return J

    res = so.least_squares(fun, u_start, jac=jac, bounds=(np.zeros(n), np.ones(n)),
                           method="trf", x_scale=1.0, ftol=cfg["ftol"], xtol=cfg["xtol"],
                           gtol=cfg["gtol"], max_nfev=cfg["max_nfev"])
    u_opt = np.clip(np.asarray(res.x, float), 0.0, 1.0)
    # the trust-region iterates stay strictly inside the bounds: a parameter within
    # 1e-6 of its range from a bound, with the cost's gradient pushing it outwards (the
    # bound's Karush–Kuhn–Tucker sign), is at that bound and is reported there
    grad = np.asarray(res.jac, float).T @ np.asarray(res.fun, float)
    u_opt = np.where((u_opt > 1.0 - BOUND_SNAP) & (grad < 0.0), 1.0, u_opt)
    u_opt = np.where((u_opt < BOUND_SNAP) & (grad > 0.0), 0.0, u_opt)
    best = records([u_opt])[0]
    r_opt = resid(best)
    # the best design evaluated (the optimizer's final point unless a failed one)
    if not best.ok:
        raise StudyError(f"the fit ended at a design that cannot be evaluated: {best.error}",
                         study.name)
    J_u = jac(u_opt)
    x_opt = np.array([best.inputs[v.path] for v in vs])
    J = J_u / span  # ∂r/∂x, SI
    st = linearized_statistics(J, r_opt, x_opt, names=[v.path for v in vs],
                               nuisance=sum(c.offset for c in curves),
                               confidence=cfg["confidence"],
                               corr_limit=cfg["corr_limit"], rse_limit=cfg["rse_limit"])
    at_bound = [bool(u_opt[j] <= 1e-9 or u_opt[j] >= 1 - 1e-9) for j in range(n)]
    params: dict[str, Any] = {}
    for j, v in enumerate(vs):
        reasons = list(st["reasons"][j])
        if at_bound[j]:
            reasons.append("at a bound (the interval assumes an interior optimum)")
        se = float(st["se"][j])
        params[v.path] = {
            "value": float(x_opt[j]), "stderr": se, "lower95": float(st["lower"][j]),
            "upper95": float(st["upper"][j]), "unit": SI_UNITS.get(v.dimension, ""),
            "display_unit": v.unit, "scale": v.scale,
            "start": float(v.start),  # type: ignore[arg-type]
            "bounds": [float(lo[j]), float(hi[j])],
            "relative_stderr": se / abs(float(x_opt[j])) if x_opt[j] != 0 else math.inf,
            "at_bound": at_bound[j],
            "identifiable": not reasons, "verdict": "identifiable" if not reasons else
            "poorly identifiable: " + "; ".join(reasons)}
    corr = {vs[a].path: {vs[b].path: float(st["corr"][a, b]) for b in range(n)}
            for a in range(n)}
    ev = fit_evaluator(study)
    sims, meas, label = ev.simulate(best.inputs)
    curve_rows = []
    diffs = []
    for i, c in enumerate(curves):
        d = sims[i] - meas[i]
        diffs.append(d)
        curve_rows.append({
            "name": c.name, "file": c.file, "channel": c.channel,
            "model_channel": c.model_channel, "operation": c.operation, "align": c.align,
            "weight": c.weight, "provider": c.provider, "why": c.why, "samples": len(c.t),
            "t": c.t.tolist(), "measured": meas[i].tolist(), "fitted": sims[i].tolist(),
            "rms": float(np.sqrt(np.mean(d * d))), "max_abs": float(np.max(np.abs(d))),
            "offset": c.offset})
    alld = np.concatenate(diffs)
    summary: dict[str, Any] = {
        "parameters": params, "correlation": corr,
        "rms": float(np.sqrt(np.mean(alld * alld))), "max_abs": float(np.max(np.abs(alld))),
        "cost": 0.5 * float(r_opt @ r_opt), "start_cost": 0.5 * float(r0 @ r0),
        "residual_variance": st["s2"], "dof": st["dof"], "samples": m,
        "jacobian_rank": st["rank"], "singular_values": st["singular_values"],
        "confidence": cfg["confidence"], "t_quantile": st["t_quantile"],
        "evaluations": len(sess.order), "converged": bool(res.status > 0),
        "scipy": {"status": int(res.status), "message": str(res.message),
                  "nfev": int(res.nfev), "njev": int(res.njev or 0),
                  "optimality": float(res.optimality)},
        "global": de_summary, "identifiable": all(p["identifiable"] for p in params.values()),
        "engine": label, "provider": sorted({c.provider for c in curves}),
        "fallbacks": sum(1 for r in sess.order if r.get("fallback") == 1.0),
        "curves": curve_rows, "history": history,
        "failed": sum(not r.ok for r in sess.order)}
    summary["profile"] = _profiles(records, resid, u_opt, st["se"] / span, cfg, vs, lo, span,
                                   J_u, r_opt)
    summary["profile_evaluations"] = len(sess.order) - summary["evaluations"]
    summary["evaluations"] = len(sess.order)
    summary["fitted_model"] = _write_model(study, best.inputs, cfg, summary)
    return list(sess.order), summary


def fit_json(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The ``fit`` object of a fit study's JSON: per parameter ``value``, ``stderr``,
    ``lower95``, ``upper95`` (the interval at the study's confidence) in ``unit`` (SI),
    ``display_unit`` (the study's ``unit``), ``identifiable`` and ``verdict``; the
    ``correlation`` matrix (by path), ``rms`` and ``max_abs`` of the residuals (SI),
    ``evaluations``, ``converged``, and the engine and provider that computed the
    curves."""
    keep = ("value", "stderr", "lower95", "upper95", "unit", "display_unit", "identifiable",
            "verdict", "at_bound")
    return {"parameters": {k: {f: p[f] for f in keep} for k, p in
                           summary["parameters"].items()},
            "correlation": summary["correlation"], "rms": summary["rms"],
            "max_abs": summary["max_abs"], "evaluations": summary["evaluations"],
            "converged": summary["converged"], "confidence": summary["confidence"],
            "identifiable": summary["identifiable"], "engine": summary["engine"],
            "provider": summary["provider"], "fallbacks": summary.get("fallbacks", 0),
            "fitted_model": summary.get("fitted_model")}


def _profiles(records: Any, resid: Any, u_opt: np.ndarray, se_u: np.ndarray,
              cfg: Mapping[str, Any], vs: Sequence[Variable], lo: np.ndarray,
              span: np.ndarray, J_u: np.ndarray, r_opt: np.ndarray) -> dict[str, Any]:
    """The cost ½Σr² along each parameter through the optimum (the others held), over
    ± ``profile_span`` standard errors (or ±5 % of the range when the standard error
    is not finite), clipped to the bounds, with the linearised model's parabola."""
    k = cfg["profile_points"]
    if k == 0:
        return {}
    out: dict[str, Any] = {}
    us: list[np.ndarray] = []
    rows: list[tuple[int, np.ndarray]] = []
    for j in range(len(vs)):
        half = cfg["profile_span"] * se_u[j] if np.isfinite(se_u[j]) and se_u[j] > 0 else 0.05
        half = min(max(half, 1e-6), 0.5)
        grid = np.clip(np.linspace(u_opt[j] - half, u_opt[j] + half, k), 0.0, 1.0)
        grid = np.unique(grid)
        for g in grid:
            u = u_opt.copy()
            u[j] = g
            us.append(u)
        rows.append((j, grid))
    recs = records(us)
    c0 = 0.5 * float(r_opt @ r_opt)
    i = 0
    for j, grid in rows:
        costs = []
        for _ in grid:
            r = resid(recs[i])
            costs.append(0.5 * float(r @ r))
            i += 1
        d = grid - u_opt[j]
        g = float(J_u[:, j] @ r_opt)
        a = float(J_u[:, j] @ J_u[:, j])
        lin = c0 + g * d + 0.5 * a * d * d
        v = vs[j]
        out[v.path] = {"values": (lo[j] + grid * span[j]).tolist(), "cost": costs,
                       "linearized": lin.tolist()}
    return out


def _write_model(study: Study, inputs: Mapping[str, float], cfg: Mapping[str, Any],
                 summary: Mapping[str, Any]) -> str | None:
    """Write the fitted model file (``[fit] model_out``, default ``NAME-fitted.toml``
    beside the study file; none for a study without a file and no ``model_out``);
    returns its path."""
    mo = cfg.get("model_out")
    if mo == "":
        return None
    if mo is None:
        if study.source is None:
            return None
        mo = str(study.source.with_name(f"{study.name}-fitted.toml"))
    text = fitted_model_text(study, inputs, summary)
    p = Path(mo)
    tmp = p.with_name(p.name + ".part")
    try:
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(p)
    except OSError as exc:
        from toggledyn.design.study import StudyError

        raise StudyError(f"cannot write the fitted model {p}: {exc.strerror or exc}",
                         "fit.model_out") from None
    return str(p)


def fitted_model_text(study: Study, inputs: Mapping[str, float],
                      summary: Mapping[str, Any]) -> str:
    """The model file of ``study`` with the fitted ``inputs`` written in
    (:func:`toggledyn.design.variables.model_file_with`), headed by a note of the fit."""
    from toggledyn.design.variables import model_file_with

    lines = [f"Fitted by toggledyn study {study.name} (kind fit) from model {study.model}.",
             "Changed values are plain SI numbers; the estimates (value ± standard error):"]
    for path, p in summary["parameters"].items():
        lines.append(f"  {path} = {p['value']:.9g} ± {p['stderr']:.3g} (SI), "
                     f"{p['verdict']}")
    lines.append(f"residual RMS {summary['rms']:.4g}, max {summary['max_abs']:.4g} (SI)")
    return model_file_with(study, inputs, lines)
