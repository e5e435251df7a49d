"""Responses of one design: the numbers a design study reads from a simulation.

This is the seam between the design studies (:mod:`toggledyn.design.study`) and the
simulation engine.  A study only ever calls :func:`compute_responses` and reads the
:data:`RESPONSES` registry (name → unit, description) to validate the names in a study
file, and :data:`OPTIONS` to validate its ``[simulation]`` table.

Every response is a float in SI units (s, m, rad, N, J; ``%`` where the name says so);
yes/no responses are 0.0 / 1.0; a response that is not defined for a run (no touch,
no closing spring) is NaN.

Every response has one definition, :func:`responses_of`, which reads a
:class:`RunOutcome`: the end state, the books (:class:`toggledyn.energy.Ledger`) and the
breaker numbers (:func:`toggledyn.breaker.results.breaker_numbers`) of one run, made
from a sampled :class:`~toggledyn.result.SimulationResult` (:func:`outcome_of_result`)
or from a compiled kernel run (:func:`toggledyn.design.fast.outcome_of_run`).

:func:`scale_closing_energy` is the closing-energy knob of the minimum-energy study.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from toggledyn.errors import ModelError
from toggledyn.model.elements import Mechanism, Spring, TorsionSpring

#: name → (unit, description) of every response :func:`compute_responses` knows
RESPONSES: dict[str, tuple[str, str]] = {
    "closed": ("", "1 if the operation ends at rest on a hard stop or at a stop condition "
               "(status 'rest' or 'stop'), else 0"),
    "t_final_s": ("s", "time at which the simulation ended"),
    "theta_final": ("rad", "final generalized coordinate (rad, or m for a sliding one)"),
    "omega_final": ("rad/s", "final generalized speed θ' (rad/s, or m/s)"),
    "energy_released_J": ("J", "energy released by springs, loads and gravity, V(0) − V(end)"),
    "closing_spring_energy_J": ("J", "energy released by the closing spring(s) over the "
                                "operation (role 'closing', or the springs named by the "
                                "option closing_springs); NaN without one"),
    "kinetic_energy_max_J": ("J", "largest kinetic energy reached"),
    "friction_loss_J": ("J", "total joint-friction loss"),
    "impact_loss_J": ("J", "total energy lost in impacts on hard stops"),
    "impacts": ("", "number of impacts on hard stops"),
    "closure_residual_rel": ("", "residual of the energy ledger at the end of the run, "
                             "relative (toggledyn.energy.Ledger.residual_rel)"),
    "peak_reaction_N": ("N", "largest joint-reaction magnitude over the motion (all joints)"),
    "energy_margin_pct": ("%", "the paper's energy margin E7/E1 (needs closing-role springs); "
                          "NaN without"),
}

#: breaker responses (models with a [breaker] table): name → (unit, description,
#: attribute of :class:`toggledyn.breaker.results.BreakerResults`)
BREAKER_RESPONSES: dict[str, tuple[str, str, str]] = {
    "latched": ("", "1 if the closing closes every pole and latches", "latched"),
    "breaker_closed": ("", "1 if every pole's contacts touch at the end", "closed"),
    "closing_time_s": ("s", "release → contact touch (last pole)", "closing_time_s"),
    "time_to_latched_s": ("s", "release → latched", "time_to_latched_s"),
    "contact_speed_at_touch_m_s": ("m/s", "contact speed at touch (mean over poles)",
                                   "contact_speed_at_touch_m_s"),
    "average_speed_m_s": ("m/s", "average closing speed over the travel window",
                          "average_speed_m_s"),
    "wipe_m": ("m", "contact-spring compression after touch at the end (least pole)",
               "wipe_m"),
    "contact_force_N": ("N", "contact force at the end (least pole)", "contact_force_N"),
    "bounce_count": ("", "contact bounces after the first touch (largest pole)",
                     "bounce_count"),
    "bounce_duration_s": ("s", "first touch → last re-touch", "bounce_duration_s"),
    "opening_time_s": ("s", "release → contact separation (last pole)", "opening_time_s"),
    "opening_speed_m_s": ("m/s", "average opening speed over the travel window",
                          "opening_speed_m_s"),
    "speed_at_separation_m_s": ("m/s", "contact speed at separation",
                                "speed_at_separation_m_s"),
    "latch_load_N": ("N", "largest latch load over the operation", "latch_load_peak_N"),
    "efficiency_eq5_pct": ("%", "efficiency by the paper's eq. 5", ""),
}
RESPONSES.update({k: v[:2] for k, v in BREAKER_RESPONSES.items()})

#: simulation options a study's ``[simulation]`` table may set: name → (dimension, help);
#: the dimension is a :data:`toggledyn.model.units.DIMENSIONS` name, or ``"text"``
OPTIONS: dict[str, tuple[str, str]] = {
    "friction": ("text", "'coupled' (default), 'lagged' (RK4 only) or 'off'"),
    "method": ("text", "'adaptive' (default, DOP853 with events) or 'rk4'"),
    "dt": ("time", "RK4 time step (s)"),
    "rtol": ("dimensionless", "relative tolerance of the adaptive integrator"),
    "t_end": ("time", "end time overriding the operation's (s)"),
    "engine": ("text", "'auto' (default: operations that need the coupled engine run on "
               "the tabulated engine where it applies), 'tabulated' (any model; an error "
               "where it does not apply) or 'coupled' (the reference engines only)"),
}

#: options a study sets by itself (not from ``[simulation]``)
INTERNAL_OPTIONS: dict[str, str] = {
    "closing_springs": "names of the springs whose release is closing_spring_energy_J "
                       "(default: springs with role 'closing')",
}

_MODES = ("preload", "stiffness", "force")

#: a study's RK4 step (s) when ``[simulation]`` sets ``method = "rk4"`` without ``dt``
RK4_DT = 1e-5


def _integrator(options: Mapping[str, Any]) -> Any:
    import toggledyn as td

    method = options.get("method", "adaptive")
    if method == "rk4":
        return td.RK4(dt=float(options.get("dt", RK4_DT)))
    if method != "adaptive":
        raise ModelError(f"method must be 'adaptive' or 'rk4', got {method!r}", "simulation")
    kw: dict[str, float] = {}
    if options.get("rtol") is not None:
        kw["rtol"] = float(options["rtol"])
        kw["atol"] = float(options["rtol"]) * 1e-2
    return td.Adaptive(**kw)


def book_response(name: str, book: Any, options: Mapping[str, Any]) -> float:
    """A response read from an energy ledger (:class:`toggledyn.energy.Ledger`):
    ``closing_spring_energy_J`` (the closing springs', or those named by the option
    ``closing_springs``), ``energy_margin_pct`` and ``efficiency_eq5_pct`` (the paper's
    books); NaN without a closing spring."""
    if name == "closing_spring_energy_J":
        springs = options.get("closing_springs")
        if springs:
            return float(sum(book.released.get(s, 0.0) for s in springs))
        has = any(r == "closing" for r in book.roles.values())
        return float(book.by_role("closing")) if has else math.nan
    if book is None or not book.by_role("closing") > 0:
        return math.nan
    if name == "energy_margin_pct":
        return float(book.paper().margin_pct)
    if name == "efficiency_eq5_pct":
        return float(book.paper().efficiency_eq5_pct)
    raise AssertionError(name)  # pragma: no cover - callers pass these three only


@dataclass
class RunOutcome:
    """What the responses read from one simulated operation, whichever engine ran it: a
    sampled :class:`~toggledyn.result.SimulationResult` (:func:`outcome_of_result`) or
    a compiled kernel run (:func:`toggledyn.design.fast.outcome_of_run`).  SI units.

    ``status``: the run's end status; ``t_final`` (s), ``theta_final`` (rad or m) and
    ``omega_final`` (rad/s or m/s; 0 when held) at the end; ``kinetic_max``: the
    largest kinetic energy the engine saw (J; the sampled result's samples, the kernel's
    steps); ``impacts``: the number of impacts on hard stops; ``peak_reaction``: the
    largest joint load (N, NaN when not tracked); ``books``: the energy ledger
    (computed on first use); ``breaker``: the breaker numbers (None when the engine
    cannot give them for this operation; computed on first use)."""

    status: str
    t_final: float
    theta_final: float
    omega_final: float
    kinetic_max: float
    impacts: int
    peak_reaction: float
    books: Callable[[], Any]
    breaker: Callable[[], Any]


def outcome_of_result(res: Any, mech: Mechanism) -> RunOutcome:
    """The :class:`RunOutcome` of a sampled simulation result of ``mech``."""
    from toggledyn.energy import ledger

    cache: dict[str, Any] = {}

    def books() -> Any:
        if "books" not in cache:
            cache["books"] = ledger(res, mech)
        return cache["books"]

    def breaker() -> Any:
        if "breaker" not in cache:
            from toggledyn.breaker.results import breaker_results

            cache["breaker"] = breaker_results(res, mech)
        return cache["breaker"]

    peaks = [float(np.max(np.abs(a))) for k, a in res.channels.items()
             if k.startswith("reaction.") and k.endswith(".magnitude")]
    return RunOutcome(res.status, res.t_end, float(res.theta[-1]), float(res.omega[-1]),
                      float(np.max(res.channels["energy.kinetic"])), len(res.impacts),
                      max(peaks) if peaks else math.nan, books, breaker)


def responses_of(out: RunOutcome, names: Sequence[str],
                 options: Mapping[str, Any]) -> dict[str, float] | None:
    """The named responses of one run (the one definition of every response, whichever
    engine ran): SI floats, yes/no as 0.0/1.0, NaN where undefined; None when a breaker
    response is asked of a run whose engine cannot give the breaker numbers."""
    values: dict[str, float] = {}
    for name in names:
        if name in BREAKER_RESPONSES:
            brk = out.breaker()
            if brk is None:
                return None
            if name == "efficiency_eq5_pct":
                v = book_response(name, out.books(), options)
            else:
                v = float(getattr(brk, BREAKER_RESPONSES[name][2]))
        elif name == "closed":
            v = 1.0 if out.status in ("rest", "stop") else 0.0
        elif name == "t_final_s":
            v = out.t_final
        elif name == "theta_final":
            v = out.theta_final
        elif name == "omega_final":
            v = out.omega_final
        elif name == "energy_released_J":
            v = out.books().total_released
        elif name == "kinetic_energy_max_J":
            v = out.kinetic_max
        elif name == "friction_loss_J":
            v = sum(out.books().friction.values())
        elif name == "impact_loss_J":
            v = sum(out.books().impacts.values())
        elif name == "impacts":
            v = float(out.impacts)
        elif name == "closure_residual_rel":
            v = out.books().residual_rel
        elif name == "peak_reaction_N":
            v = out.peak_reaction
        elif name in ("closing_spring_energy_J", "energy_margin_pct"):
            v = book_response(name, out.books(), options)
        else:  # pragma: no cover - the callers check the names
            raise AssertionError(name)
        values[name] = float(v)
    return values


def compute_responses(mech: Mechanism, operation: str | None, names: Sequence[str],
                      options: Mapping[str, Any]) -> dict[str, float]:
    """Simulate ``operation`` of ``mech`` (default: its first) and return the named
    responses (SI floats; yes/no as 0.0/1.0; NaN where undefined; see
    :func:`responses_of`).

    ``options``: keys of :data:`OPTIONS` (friction scheme, integrator, end time) and of
    :data:`INTERNAL_OPTIONS`.  Raises :class:`~toggledyn.errors.ModelError` for an
    unknown response name and any :class:`~toggledyn.errors.ToggledynError` the
    simulation raises.
    """
    import toggledyn as td

    unknown = [n for n in names if n not in RESPONSES]
    if unknown:
        raise ModelError(f"unknown response(s) {', '.join(unknown)}; known: "
                         f"{', '.join(RESPONSES)}", "responses")
    t_end = options.get("t_end")
    res = td.simulate(mech, operation, integrator=_integrator(options),
                      friction=options.get("friction", "coupled"),
                      t_end=None if t_end is None else float(t_end),
                      engine=options.get("engine", "auto"))
    out = responses_of(outcome_of_result(res, mech), names, options)
    assert out is not None  # a sampled result always gives the breaker numbers
    return out


def closing_springs(mech: Mechanism, names: Sequence[str] | None = None
                    ) -> list[Spring | TorsionSpring]:
    """The closing springs of ``mech``: those named (springs or torsion springs), or by
    default every :class:`Spring` with ``role == "closing"``."""
    if names is None:
        found: list[Spring | TorsionSpring] = [
            f for f in mech.forces if isinstance(f, Spring) and f.role == "closing"]
        if not found:
            raise ModelError("the model has no closing spring: give a spring role = "
                             "'closing' in the model file, or name the springs to scale "
                             "(springs = [...] in the study)", mech.name)
        return found
    out: list[Spring | TorsionSpring] = []
    elastic = {f.name: f for f in mech.forces if isinstance(f, Spring | TorsionSpring)}
    for n in names:
        if n not in elastic:
            raise ModelError(f"no spring or torsion spring named {n!r}; the model has: "
                             f"{', '.join(elastic) or 'none'}", mech.name)
        out.append(elastic[n])
    if not out:
        raise ModelError("the list of closing springs is empty", mech.name)
    return out


def _table_name(f: Spring | TorsionSpring) -> str:
    return f"{'springs' if isinstance(f, Spring) else 'torsion_springs'}.{f.name}"


def scale_closing_energy(mech: Mechanism, factor: float, mode: str = "preload",
                         springs: Sequence[str] | None = None) -> Mechanism:
    """A variant of ``mech`` whose closing springs are scaled by ``factor`` (> 0).

    ``mode``:

    * ``"preload"`` — multiply each spring's preload (N, or N·m for a torsion spring),
      keeping its stiffness: the spring must be defined by ``preload``;
    * ``"stiffness"`` — multiply the stiffness (and a force table's forces), keeping
      ``free_length`` / ``free_angle`` or ``preload``;
    * ``"force"`` — multiply stiffness and preload (and a table): the whole force law
      scales, so the stored energy does too.

    ``springs``: names of the springs (or torsion springs) to scale; default every
    spring with ``role = "closing"``.  Raises :class:`ModelError` naming the spring when
    the mode does not apply to it, and when the model has no closing spring.
    """
    if mode not in _MODES:
        raise ModelError(f"mode must be one of {', '.join(_MODES)}, got {mode!r}",
                         "closing-energy scaling")
    if not (isinstance(factor, int | float) and math.isfinite(factor) and factor > 0):
        raise ModelError(f"the scale factor must be a finite number > 0, got {factor!r}",
                         "closing-energy scaling")
    targets = closing_springs(mech, springs)
    new: dict[str, Any] = {}
    for f in targets:
        changes: dict[str, Any] = {}
        if mode == "preload":
            if f.preload is None:
                by = "free_length" if isinstance(f, Spring) else "free_angle"
                raise ModelError(f"is defined by {by}, not preload, so its preload cannot "
                                 "be scaled; use mode 'stiffness' or 'force', or give the "
                                 "spring a preload in the model", _table_name(f))
            changes["preload"] = f.preload * factor
        else:
            changes["stiffness"] = f.stiffness * factor
            if isinstance(f, Spring) and f.table is not None:
                changes["table"] = tuple((d, F * factor) for d, F in f.table)
            if mode == "force" and f.preload is not None:
                changes["preload"] = f.preload * factor
        new[id(f)] = replace(f, **changes)
    return replace(mech, forces=tuple(new.get(id(f), f) for f in mech.forces))


def scale_friction(mech: Mechanism, factor: float) -> Mechanism:
    """A variant of ``mech`` with every joint's friction coefficients (``mu`` and
    ``mu_static``) multiplied by ``factor`` (≥ 0): friction growing over life."""
    if not (isinstance(factor, int | float) and math.isfinite(factor) and factor >= 0):
        raise ModelError(f"the friction factor must be a finite number >= 0, got {factor!r}",
                         "friction scaling")
    # a frictionless joint keeps its object (0 × factor is 0): a study's variant shares
    # it with the model, and its checks (toggledyn.model.validation.CHECKED_BASE)
    joints = tuple(j if j.mu == 0.0 and not j.mu_static else
                   replace(j, mu=j.mu * factor,
                           mu_static=None if j.mu_static is None else j.mu_static * factor)
                   for j in mech.joints)
    return replace(mech, joints=joints)
