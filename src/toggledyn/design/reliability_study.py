"""The ``reliability-design`` study kind: the least design value (closing-spring preload,
stiffness, any model path or ``@closing_energy``) whose probability of failure at end of
life stays below a target with a given confidence.

Limit state.  The failure definition is the study's ``success`` criteria (latched,
closing time, touch speed, contact force, …: :class:`~toggledyn.design.study.Criterion`);
a simulation error counts as a failure.  For one draw u of the uncertain inputs (in
standard-normal space) the design fails below a *critical design value* d*(u) and
succeeds above it — the per-sample counterpart of the dynamic margin
(:mod:`toggledyn.design.margin`).  d*(u) is bracketed by bisection on the design
variable with the binary criteria themselves (a latching energy that stalls the
mechanism short of the latch and one that latches with joules to spare are a hair
apart in preload, so no response of the run is continuous across the boundary; d*(u)
is).  The limit state is g(u; d) = d − d*(u): P(fail | d) = P[d*(U) > d].

Method (:mod:`toggledyn.design.reliability`).

1. Inverse FORM: the largest d*(u) on the sphere ‖u‖ = β_t, β_t = Φ⁻¹(1 − target), by
   advanced mean value iterations — the design value whose FORM failure probability is
   the target, and the design point u* (the most probable failing combination).
2. Importance sampling around u*: N draws from N(u*, I), each with its critical value
   (lock-step bisection of all samples, one batch per round) and likelihood ratio.  The
   same draws give P(fail | d) for *every* d (a weighted survival function of d*: the
   margin curve is smooth and monotone, common random numbers by construction), its
   standard error, CoV and one-sided upper bound.
3. The optimum: the least d whose upper bound is at most the target.

Life model (``operations`` N): the friction coefficients of every joint grow linearly
with the operation count, μ(N) = μ₀ (1 + a N / 1000), a ~ ``friction_growth`` (growth
per 1000 operations); the closing springs relax linearly, preload (or the
``spring_relaxation.mode``) factor 1 − b N / 1000, b ~ ``spring_relaxation`` (loss per
1000 operations).  Both rates are uncertain inputs of their own.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy import stats

from toggledyn.design import reliability as rel

if TYPE_CHECKING:
    from toggledyn.design.study import Criterion, Record, Variable, _Session
    from toggledyn.model.elements import Mechanism

#: life-drift inputs: config key → (pseudo-variable, sign of the drift, label)
DRIFT = {"friction_growth": ("@friction", 1.0, "friction growth per 1000 operations"),
         "spring_relaxation": ("@relaxation", -1.0, "closing-spring relaxation per 1000 "
                               "operations")}
_KEYS = {"target", "confidence", "success", "operations", "uncertain", "friction_growth",
         "spring_relaxation", "samples", "seed", "tol", "form_step", "form_maxiter",
         "objective", "curve_points", "mc_samples", "subset_samples"}


@dataclass(frozen=True)
class Input:
    """One uncertain input: ``name`` (a model path, or ``friction_growth`` /
    ``spring_relaxation``), its :class:`~toggledyn.design.reliability.Marginal` (SI, or
    a fraction per 1000 operations for the drifts), ``unit`` and ``scale`` (display),
    ``nominal`` (the model's value)."""

    name: str
    marginal: rel.Marginal
    unit: str = ""
    scale: float = 1.0
    nominal: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        m = self.marginal
        return {"name": self.name, "distribution": m.kind, "a": m.a, "b": m.b,
                "shape": m.shape, "sigmas": m.sigmas, "unit": self.unit,
                "nominal": self.nominal}


# ------------------------------------------------------------------------------ loading
def reliability_config(t: Any, variables: list[Variable],
                       registry: Mapping[str, tuple[str, str]], mech: Mechanism,
                       ev: Mapping[str, Any], where: str) -> dict[str, Any]:
    """Check the ``[reliability_design]`` table (see ``docs/studies.md``); SI values."""
    from toggledyn.design.study import (
        StudyError,
        _check_response,
        _check_variant,
        _criteria,
        _distribution,
        _float,
        _int,
        _keys,
        _variables,
    )

    _keys(t, _KEYS, where)
    if len(variables) != 1:
        raise StudyError(f"a reliability-design study takes exactly one [[variables]] entry "
                         f"(the design variable, with lower and upper), got {len(variables)}",
                         where.split(": [")[0] + ": variables")
    dv = variables[0]
    target = _float(t.get("target", 1e-4), f"{where}.target")
    if not 0 < target < 0.5:
        raise StudyError(f"target must lie in (0, 0.5), got {target!r}", f"{where}.target")
    conf = _float(t.get("confidence", 0.95), f"{where}.confidence")
    if not 0.5 <= conf < 1:
        raise StudyError(f"confidence must lie in [0.5, 1), got {conf!r}",
                         f"{where}.confidence")
    success = _criteria(t.get("success", "latched" if "latched" in registry else "closed"),
                        registry, f"{where}.success")
    ops = _float(t.get("operations", 0), f"{where}.operations")
    if not 0 <= ops <= 1e7:
        raise StudyError(f"operations (the operation count at end of life) must lie in "
                         f"[0, 1e7], got {ops!r}", f"{where}.operations")
    inputs: list[Input] = []
    raw = t.get("uncertain", [])
    for v in _variables(raw, "montecarlo", mech, f"{where}.uncertain", ev):
        d = v.distribution
        assert d is not None
        if v.path == "@closing_energy":
            raise StudyError(f"{v.path} is the design variable's knob; give its tolerance on "
                             "a model path", f"{where}.uncertain")
        inputs.append(Input(v.path, rel.Marginal(d.kind, d.a, d.b, d.shape, d.sigmas),
                            v.unit, v.scale, v.nominal))
    for key, (pseudo, sign, _label) in DRIFT.items():
        if key not in t:
            continue
        w = f"{where}.{key}"
        sub = t[key]
        from toggledyn.design.study import _DIST_KEYS

        allowed = _DIST_KEYS - {"unit"} | ({"mode"} if key == "spring_relaxation" else set())
        _keys(sub, allowed, w, ("distribution",))
        if any(i.name == pseudo for i in inputs) or dv.path == pseudo:
            raise StudyError(f"{pseudo} is also given as a variable", w)
        d = _distribution(sub, "dimensionless", 0.0, w)
        m = rel.Marginal(d.kind, d.a, d.b, d.shape, d.sigmas)
        worst = 1.0 + sign * ops / 1000.0 * (m.bounds[1] if sign < 0 else m.bounds[0])
        hi = m.bounds[1]
        if not m.is_normal and sign < 0 and not worst > 0:
            raise StudyError(f"at {ops:g} operations the largest rate {hi:g} per 1000 "
                             f"operations gives the factor {worst:g}; it must stay > 0", w)
        if not m.is_normal:
            _check_variant(mech, {pseudo: max(worst, 1e-6)}, w, ev)
        inputs.append(Input(key, m, "per 1000 operations", 1.0, 0.0))
    if not inputs:
        raise StudyError("give the uncertain inputs: [[reliability_design.uncertain]] "
                         "entries with distributions, or [reliability_design.friction_growth]"
                         " / [reliability_design.spring_relaxation]", where)
    spread = [i for i in inputs if i.marginal.spread > 0]
    if not spread:
        raise StudyError("every uncertain input has zero spread: nothing is uncertain",
                         where)
    objective = t.get("objective", "closing_spring_energy_J")
    _check_response(objective, registry, f"{where}.objective")
    assert dv.lower is not None
    assert dv.upper is not None
    tol = (_float(t["tol"], f"{where}.tol") if "tol" in t
           else 1e-3 * (dv.upper - dv.lower))
    if not 0 < tol < (dv.upper - dv.lower) / 4:
        raise StudyError(f"tol (the resolution of the critical design value, in the design "
                         f"variable's SI unit) must be > 0 and below a quarter of the bounds' "
                         f"range, got {tol!r}", f"{where}.tol")
    step = _float(t.get("form_step", 0.3), f"{where}.form_step")
    if not 0 < step <= 1:
        raise StudyError(f"form_step (finite-difference step in standard-normal units) must "
                         f"lie in (0, 1], got {step!r}", f"{where}.form_step")
    return {"target": target, "confidence": conf, "success": success, "operations": ops,
            "inputs": tuple(inputs), "objective": objective, "tol": tol,
            "samples": _int(t.get("samples", 400), f"{where}.samples", 20, 100_000),
            "seed": _int(t.get("seed", 0), f"{where}.seed", 0),
            "form_step": step,
            "form_maxiter": _int(t.get("form_maxiter", 8), f"{where}.form_maxiter", 1, 100),
            "curve_points": _int(t.get("curve_points", 11), f"{where}.curve_points", 2, 200),
            "mc_samples": _int(t.get("mc_samples", 0), f"{where}.mc_samples", 0, 1_000_000),
            "subset_samples": _int(t.get("subset_samples", 0), f"{where}.subset_samples", 0,
                                   100_000)}


def config_json(cfg: Mapping[str, Any]) -> dict[str, Any]:
    """The config as JSON-ready data (for the definition hash)."""
    out = dict(cfg)
    out["inputs"] = [i.as_dict() for i in cfg["inputs"]]
    out["success"] = [c.as_dict() for c in cfg["success"]]
    return out


# ------------------------------------------------------------------------------ running
class _Problem:
    """Designs, failures and critical values of one reliability-design run."""

    def __init__(self, sess: _Session) -> None:
        from toggledyn.design.study import _round

        self.sess = sess
        self.study = sess.study
        cfg = self.study.config
        self.cfg = cfg
        self.dv = self.study.variables[0]
        self.inputs: tuple[Input, ...] = cfg["inputs"]
        self.active = [k for k, i in enumerate(self.inputs) if i.marginal.spread > 0]
        self.crit: tuple[Criterion, ...] = cfg["success"]
        self.round = _round
        self.lower = float(self.dv.lower)  # type: ignore[arg-type]
        self.upper = float(self.dv.upper)  # type: ignore[arg-type]
        self.tol = float(cfg["tol"])
        self.contradictions = 0

    @property
    def n(self) -> int:
        return len(self.active)

    def values(self, u: np.ndarray) -> list[float]:
        """The inputs' values (own units: SI, or per 1000 operations) at u (active
        coordinates; a zero-spread input sits at its centre)."""
        full = []
        j = 0
        for k, inp in enumerate(self.inputs):
            if k in self.active:
                full.append(float(inp.marginal.from_u(u[j])))
                j += 1
            else:
                full.append(float(inp.marginal.from_u(0.0)))
        return full

    def design(self, x: Sequence[float], d: float, *, drift: bool = True
               ) -> dict[str, float]:
        """The model design of input values x at design value d (SI)."""
        r = self.round
        out: dict[str, float] = {self.dv.path: r(d)}
        ops = self.cfg["operations"]
        for inp, v in zip(self.inputs, x, strict=True):
            if inp.name in DRIFT:
                pseudo, sign, _ = DRIFT[inp.name]
                if drift:
                    out[pseudo] = r(max(1.0 + sign * v * ops / 1000.0, 1e-6))
            elif inp.name == self.dv.path:
                # a tolerance on the design variable itself scales with the design value
                out[inp.name] = r(d * v / inp.nominal if inp.nominal else d + v)
            else:
                out[inp.name] = r(v)
        return out

    def evaluate(self, designs: Sequence[dict[str, float]]) -> list[Record]:
        items = [({"x": [d[k] for k in sorted(d)], "p": sorted(d)}, None, d)
                 for d in designs]
        return self.sess.evaluate(items)

    def ok(self, rec: Record) -> bool:
        return rec.ok and all(c.satisfied(rec.get(c.response)) for c in self.crit)

    def critical(self, us: np.ndarray, guess: np.ndarray | None = None,
                 half: float | np.ndarray | None = None, tol: float | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Bracket the critical design value of every row of ``us`` (lock-step
        bisection, one batch of designs per round): (lo_fails, hi_ok) per row; lo = −inf
        when the lower bound already succeeds (the critical value is at most the lower
        bound), hi = +inf when the upper bound still fails.  ``guess`` ± ``half``: the
        first bracket tried (default the bounds), widened by doubling as needed."""
        tol = self.tol if tol is None else tol
        m = len(us)
        xs = [self.values(u) for u in us]
        lo = np.full(m, -math.inf)
        hi = np.full(m, math.inf)
        if guess is None:
            a = np.full(m, self.lower)
            b = np.full(m, self.upper)
            hw = np.full(m, (self.upper - self.lower) / 2)
        else:
            hw = np.broadcast_to(np.asarray(half, float), (m,)).copy()
            a = np.clip(guess - hw, self.lower, self.upper)
            b = np.clip(guess + hw, self.lower, self.upper)
        # first bracket: both ends
        pts: list[tuple[int, float]] = [(i, a[i]) for i in range(m)] + \
            [(i, b[i]) for i in range(m) if b[i] != a[i]]
        while pts:
            recs = self.evaluate([self.design(xs[i], d) for i, d in pts])
            for (i, d), rec in zip(pts, recs, strict=True):
                if self.ok(rec):
                    hi[i] = min(hi[i], d)
                else:
                    lo[i] = max(lo[i], d)
            pts = []
            for i in range(m):
                if lo[i] >= hi[i]:  # not monotone: a failure at or above a success
                    hi[i] = math.inf  # conservative: search above the highest failure
                    self.contradictions += 1
                if math.isinf(lo[i]) and hi[i] <= self.lower:
                    continue  # succeeds at the lower bound
                if math.isinf(hi[i]) and lo[i] >= self.upper:
                    continue  # fails at the upper bound
                if math.isinf(lo[i]):
                    hw[i] *= 2
                    pts.append((i, max(self.lower, hi[i] - hw[i])))
                elif math.isinf(hi[i]):
                    hw[i] *= 2
                    pts.append((i, min(self.upper, lo[i] + hw[i])))
                elif hi[i] - lo[i] > tol:
                    pts.append((i, 0.5 * (lo[i] + hi[i])))
        return lo, hi

    def point(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """A smooth value of the critical design value for FORM: the bracket's middle;
        at the bounds the bound (the function is clipped there)."""
        return np.where(np.isinf(lo), self.lower,
                        np.where(np.isinf(hi), self.upper, 0.5 * (lo + hi)))


def run_reliability(sess: _Session) -> tuple[list[Record], dict[str, Any]]:
    """The ``reliability-design`` study (module docstring)."""
    pb = _Problem(sess)
    cfg = pb.cfg
    target, conf = cfg["target"], cfg["confidence"]
    beta_t = float(-stats.norm.ppf(target))
    n = pb.n
    form_tol = pb.tol / 4
    last: dict[str, float] = {}

    def fun(us: np.ndarray) -> np.ndarray:
        """Critical design values of the rows of ``us`` (the first row bracketed from
        the last value seen, or over the bounds; the others from the first's value)."""
        g = last.get("c")
        if g is None:
            lo, hi = pb.critical(us[:1], tol=form_tol)
        else:
            lo, hi = pb.critical(us[:1], np.array([g]), 8 * pb.tol, tol=form_tol)
        first = float(pb.point(lo, hi)[0])
        last["c"] = first
        if len(us) == 1:
            return np.array([first])
        lo, hi = pb.critical(us[1:], np.full(len(us) - 1, first), 8 * pb.tol, tol=form_tol)
        return np.concatenate([[first], pb.point(lo, hi)])

    inv = rel.inverse_form(fun, n, beta_t, h=cfg["form_step"], maxiter=cfg["form_maxiter"])
    form_evals = len(sess.order)
    # importance sampling around the design point
    u, w = rel.importance_sample(cfg["samples"], inv.u, cfg["seed"])
    lin = inv.value + (u - inv.u) @ inv.gradient
    half = max(2 * pb.tol, 0.02 * float(np.linalg.norm(inv.gradient)))
    lo, hi = pb.critical(u, np.clip(lin, pb.lower, pb.upper), half)
    is_evals = len(sess.order) - form_evals
    crit_hi = hi.copy()  # conservative: fails below the lowest success seen
    found = rel.least_design(crit_hi, w, target, conf, lower=pb.lower)
    # plain Monte Carlo of the critical values (a check, where affordable)
    mc: dict[str, Any] | None = None
    if cfg["mc_samples"]:
        u_mc, _w_mc = rel.importance_sample(cfg["mc_samples"], np.zeros(n), cfg["seed"] + 1)
        g0 = inv.value - float(inv.u @ inv.gradient)  # the linearization's value at u = 0
        lin0 = g0 + u_mc @ inv.gradient
        _lo_mc, hi_mc = pb.critical(u_mc, np.clip(lin0, pb.lower, pb.upper), half)
        mc = {"samples": cfg["mc_samples"], "critical": hi_mc.tolist(),
              "evaluations": len(sess.order) - form_evals - is_evals}
    # subset simulation of P[d*(U) > d_opt] (a check that needs no design point)
    sus: dict[str, Any] | None = None
    if cfg["subset_samples"] and found is not None:
        g0 = inv.value - float(inv.u @ inv.gradient)

        def y_of(us: np.ndarray) -> np.ndarray:
            _lo, hi_s = pb.critical(us, np.clip(g0 + us @ inv.gradient, pb.lower,
                                                 pb.upper), half)
            return hi_s

        before = len(sess.order)
        ss = rel.subset_simulation(y_of, n, found[0], n_level=cfg["subset_samples"],
                                   seed=cfg["seed"] + 2)
        sus = {"design": found[0], "p_fail": ss.p, "cov_independent_chains": ss.cov,
               "levels": ss.levels, "level_p": ss.level_p, "acceptance": ss.acceptance,
               "samples_per_level": cfg["subset_samples"],
               "simulations": len(sess.order) - before}
    # margin curve: P(fail | d) on a grid of designs and the objective (new mechanism,
    # nominal inputs) there
    d_opt = found[0] if found is not None else math.nan
    # the curve spans reliability indices 1 to 5.5 by the FORM linearization about the
    # design point, β(d) ≈ β_t + (d − d_FORM)/‖∇d*‖
    gnorm = float(np.linalg.norm(inv.gradient))
    betas = np.linspace(1.0, 5.5, cfg["curve_points"])
    grid = np.clip(inv.value + (betas - beta_t) * gnorm, pb.lower, pb.upper)
    extra = [d for d in (d_opt, inv.value) if math.isfinite(d)]
    ds = np.unique(np.round(np.concatenate([grid, extra]), 12))
    x_nom = [i.nominal if i.name not in DRIFT else 0.0 for i in pb.inputs]
    obj = cfg["objective"]
    recs_obj = pb.evaluate([pb.design(x_nom, d, drift=False) for d in ds])
    obj_at = {float(d): r for d, r in zip(ds, recs_obj, strict=True)}
    curve = []
    ests = rel.survival_curve(crit_hi, w, ds, conf)
    mc_curve = (rel.survival_curve(np.array(mc["critical"]), np.ones(cfg["mc_samples"]), ds,
                                   conf) if mc is not None else None)
    for k, (d, est, rec) in enumerate(zip(ds, ests, recs_obj, strict=True)):
        b_lin = beta_t + (float(d) - inv.value) / gnorm if gnorm > 0 else math.nan
        row = {"design": float(d), "shown": pb.dv.display(float(d)),
               "objective": rec.get(obj), **est.as_dict(),
               "beta_form": b_lin, "p_form": float(stats.norm.sf(b_lin))}
        if mc_curve is not None:
            from scipy.stats import binomtest

            m = mc_curve[k]
            ci = binomtest(m.failures, m.n).proportion_ci(confidence_level=conf,
                                                          method="exact")
            row["mc"] = {"p_fail": m.p, "failures": m.failures, "samples": m.n,
                         "ci": [float(ci.low), float(ci.high)]}
        curve.append(row)
    objs = [r["objective"] for r in curve if math.isfinite(r["objective"])]
    monotone_obj = all(b >= a for a, b in itertools.pairwise(objs))
    # the design point in the inputs' own units, sensitivities
    x_star = pb.values(inv.u)
    dpoint = []
    for j, k in enumerate(pb.active):
        inp = pb.inputs[k]
        du = float(inp.marginal.from_u(inv.u[j] + 1e-6) - inp.marginal.from_u(inv.u[j])) / 1e-6
        # a tolerance on the design variable scales with the design value: shown at
        # the FORM design value
        f = (inv.value / inp.nominal if inp.name == pb.dv.path and inp.nominal else 1.0)
        row = {"input": inp.name, "unit": inp.unit, "u": float(inv.u[j]),
               "value": x_star[k] * f, "shown": x_star[k] * f / inp.scale,
               "median": float(inp.marginal.from_u(0.0)) * f / inp.scale,
               "sd": inp.marginal.spread * f / inp.scale,
               "support": ([None, None] if inp.marginal.is_normal else
                           [b * f / inp.scale for b in inp.marginal.bounds]),
               "scaled_by_design": f != 1.0,
               "alpha": float(inv.alpha[j]), "importance": float(inv.alpha[j] ** 2),
               "dcritical_du": float(inv.gradient[j]),
               "dcritical_dx": float(inv.gradient[j] / (du * f)) if du else math.nan}
        if inp.name in DRIFT:
            _pseudo, sign, _ = DRIFT[inp.name]
            row["factor_at_end_of_life"] = 1.0 + sign * x_star[k] * cfg["operations"] / 1000
        dpoint.append(row)
    opt: dict[str, Any] = {"reached": found is not None}
    if found is not None:
        d, est = found
        rec = obj_at.get(float(np.round(d, 12)))
        opt.update({"design": d, "shown": pb.dv.display(d), "unit": pb.dv.unit,
                    "objective": None if rec is None else rec.get(obj),
                    "responses": None if rec is None else rec.responses,
                    "at_lower_bound": d <= pb.lower, **est.as_dict()})
        below = d - pb.tol
        if below >= pb.lower:
            b = rel.is_estimate(crit_hi > below, w, conf)
            opt["cheaper"] = {"design": below, **b.as_dict()}
    summary: dict[str, Any] = {
        "design_variable": pb.dv.path, "unit": pb.dv.unit, "bounds": [pb.lower, pb.upper],
        "target": target, "confidence": conf, "beta_target": beta_t,
        "operations": cfg["operations"], "success": [c.describe() for c in pb.crit],
        "objective": obj, "objective_monotone": monotone_obj,
        "method": "inverse FORM (advanced mean value) + importance sampling at the design "
                  "point",
        "optimum": opt,
        "form": {"design": inv.value, "beta": beta_t, "p_form": target, "u": inv.u.tolist(),
                 "converged": inv.converged, "iterations": inv.iterations,
                 "history": inv.history, "dbeta_ddesign": 1.0 / gnorm if gnorm else math.inf,
                 "simulations": form_evals},
        "design_point": dpoint,
        "importance_sampling": {"samples": cfg["samples"], "seed": cfg["seed"],
                                "simulations": is_evals,
                                "critical_below_lower": int(np.sum(np.isinf(lo))),
                                "critical_above_upper": int(np.sum(np.isinf(hi))),
                                "u": u.tolist(), "weights": w.tolist(),
                                "critical": crit_hi.tolist()},
        "monte_carlo": None if mc is None else {k: mc[k] for k in ("samples", "evaluations")},
        "subset_simulation": sus,
        "curve": curve, "simulations": len(sess.order),
        "failed": sum(not r.ok for r in sess.order),
        "contradictions": pb.contradictions}
    if found is not None:
        text = optimum_model_text(sess.study, {pb.dv.path: found[0]})
        summary["optimum"]["model_toml"] = text
        store = sess.store
        if store is not None:
            p = Path(str(store.path)).with_suffix("")
            out = p.parent / f"{p.name}-optimum.toml"
            out.write_text(text, encoding="utf-8")
            summary["optimum"]["model_file"] = str(out)
    return list(sess.order), summary


# ------------------------------------------------------------------------------ text
def summary_lines(result: Any) -> list[str]:
    """The text summary of a reliability-design result (the ``study`` command's)."""
    s = result.summary
    opt = s["optimum"]
    unit = s["unit"] or ""
    lines = [f"failure    not ({' and '.join(s['success'])}), at {s['operations']:g} "
             "operations",
             f"target     P(fail) <= {s['target']:g} with {100 * s['confidence']:.0f} % "
             f"confidence (beta = {s['beta_target']:.4g})",
             f"method     {s['method']}"]
    if opt.get("reached"):
        lines.append(f"optimum    {s['design_variable']} = {opt['shown']:.6g} {unit}: "
                     f"{s['objective']} = {opt['objective']:.6g}")
        lines.append(f"P(fail)    {opt['p_fail']:.3g} (CoV {opt['cov']:.2f}, upper bound "
                     f"{opt['upper']:.3g}; {opt['failures']} of {opt['samples']} "
                     "importance samples fail)")
        ch = opt.get("cheaper")
        if ch:
            lines.append(f"cheaper    at {ch['design']:.6g}: P(fail) {ch['p_fail']:.3g}, upper "
                         f"bound {ch['upper']:.3g}")
    else:
        lines.append("optimum    not reached: no design within the bounds meets the target "
                     "(raise upper, or more samples)")
    f = s["form"]
    lines.append(f"FORM       design value at beta_target: {f['design']:.6g} {unit} "
                 f"({f['iterations']} iterations, converged {f['converged']})")
    lines.append("design point (most probable failure):")
    header = ["input", "unit", "median", "design point", "u", "importance"]
    rows = [[r["input"], r["unit"] or "-", f"{r['median']:.6g}", f"{r['shown']:.6g}",
             f"{r['u']:+.3f}", f"{r['importance']:.3f}"] for r in s["design_point"]]
    widths = [max(len(h), *(len(r[k]) for r in rows)) for k, h in enumerate(header)]
    lines.append("  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)))
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    eol = [f"{r['input']} factor {r['factor_at_end_of_life']:.4g}" for r in s["design_point"]
           if "factor_at_end_of_life" in r]
    if eol:
        lines.append(f"  at {s['operations']:g} operations: " + ", ".join(eol))
    lines.append("margin curve:")
    lines.append(f"{'design':>12}  {s['objective']:>24}  {'P(fail)':>10}  {'upper':>10}  "
                 f"{'FORM':>10}")
    for r in s["curve"]:
        lines.append(f"{r['shown']:>12.6g}  {r['objective']:>24.6g}  {r['p_fail']:>10.3g}  "
                     f"{r['upper']:>10.3g}  {r['p_form']:>10.3g}")
    lines.append(f"simulations {s['simulations']} (FORM {f['simulations']}, importance "
                 f"sampling {s['importance_sampling']['simulations']})")
    if opt.get("model_file"):
        lines.append(f"model      {opt['model_file']}")
    elif opt.get("model_file_note"):
        lines.append(f"model      {opt['model_file_note']}")
    if s.get("contradictions"):
        lines.append(f"warning    {s['contradictions']} samples failed above a design value "
                     "that succeeded (not monotone); their highest failure was kept")
    return lines


# ------------------------------------------------------------------------------ model file
def optimum_model_text(study: Any, design: Mapping[str, float]) -> str:
    """The model file of the optimum: the study's model with its ``[set]`` and
    ``design`` written in (:func:`toggledyn.design.variables.model_file_with`)."""
    from toggledyn.design.variables import model_file_with

    header = [f"Written by toggledyn study {study.name} (kind reliability-design): "
              + ", ".join(f"{k} = {v:.6g}" for k, v in {**study.fixed, **design}.items())
              + " (SI)."]
    return model_file_with(study, design, header)
