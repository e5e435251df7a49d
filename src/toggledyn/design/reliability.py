"""Small failure probabilities: FORM design points and importance sampling.

Pure numpy/scipy (no toggledyn imports), so every estimator here is tested on analytic
limit states.  The reliability-design study (:mod:`toggledyn.design.reliability_study`)
drives them with simulations.

Conventions: the uncertain inputs are independent; each maps to one standard-normal
variable u (:class:`Marginal`, the Rosenblatt/Nataf transform for independent inputs,
x = F⁻¹(Φ(u))).  A *limit state* g(u) is negative where the design fails; the failure
probability is P = P[g(U) < 0], U ~ N(0, I).

* :func:`hlrf` — the FORM design point (most probable failure point) by the
  Hasofer–Lind–Rackwitz–Fiessler iteration with an Armijo-damped step (the improved
  HL-RF of Zhang and Kiureghian), gradients by forward differences evaluated as one
  batch; reliability index β = ‖u*‖, P_FORM = Φ(−β), importance factors α² ;
* :func:`inverse_form` — the inverse problem (performance measure approach): the
  largest value of a function on the sphere ‖u‖ = β_target (advanced mean value
  iterations), i.e. the design value whose FORM reliability index is β_target;
* :func:`importance_sample` — draws from N(u*, I) with the likelihood ratios
  w = φ(u)/φ(u − u*);
* :func:`is_estimate` — the estimate Σ wᵢ 1ᵢ / N, its standard error, coefficient of
  variation and one-sided upper confidence bound (normal approximation of the mean);
* :func:`subset_simulation` — P[Y(U) > y] by subset simulation (modified Metropolis),
  an estimator that needs no design point (a cross-check of importance sampling);
* :func:`survival_curve`, :func:`least_design` — for a design value d and a critical
  value d*(u) per sample (fails iff d < d*(u)): P(fail | d) for every d at once, and
  the least d whose upper confidence bound is at most a target.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import stats

#: a batch of points (rows) in standard-normal space → one value per row
BatchFunction = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Marginal:
    """One independent uncertain input and its map to a standard-normal variable.

    ``kind``: ``"normal"`` (``a`` mean, ``b`` standard deviation), ``"uniform"`` (``a``
    lower, ``b`` upper) or ``"tolerance"`` (``a`` nominal, ``b`` ± tolerance; ``shape``
    ``"uniform"`` over the band or ``"normal"`` with σ = b / ``sigmas``).  Values in the
    input's own unit (whatever a and b are in).
    """

    kind: str
    a: float
    b: float
    shape: str = "uniform"
    sigmas: float = 3.0

    @property
    def is_normal(self) -> bool:
        return self.kind == "normal" or (self.kind == "tolerance" and self.shape == "normal")

    @property
    def bounds(self) -> tuple[float, float]:
        """The support's ends (infinite for a normal input)."""
        if self.is_normal:
            return -math.inf, math.inf
        if self.kind == "uniform":
            return self.a, self.b
        return self.a - self.b, self.a + self.b

    @property
    def spread(self) -> float:
        """Standard deviation (0: a fixed value)."""
        if self.kind == "normal":
            return self.b
        if self.is_normal:
            return self.b / self.sigmas
        lo, hi = self.bounds
        return (hi - lo) / math.sqrt(12.0)

    def from_u(self, u: np.ndarray | float) -> np.ndarray:
        """The input value(s) at standard-normal value(s) u: x = F⁻¹(Φ(u))."""
        u = np.asarray(u, float)
        if self.is_normal:
            sd = self.b if self.kind == "normal" else self.b / self.sigmas
            return self.a + sd * u
        lo, hi = self.bounds
        return lo + (hi - lo) * stats.norm.cdf(u)

    def to_u(self, x: np.ndarray | float) -> np.ndarray:
        """The standard-normal value(s) of input value(s) x: u = Φ⁻¹(F(x))."""
        x = np.asarray(x, float)
        if self.is_normal:
            sd = self.b if self.kind == "normal" else self.b / self.sigmas
            return (x - self.a) / sd
        lo, hi = self.bounds
        return stats.norm.ppf(np.clip((x - lo) / (hi - lo), 1e-300, 1.0 - 1e-16))


# ------------------------------------------------------------------------------ FORM
@dataclass
class FormResult:
    """A FORM design point: ``u`` (standard normal), ``beta`` = ‖u‖ (signed: negative
    when the origin fails), ``p_form`` = Φ(−β), ``alpha`` the unit vector −∇g/‖∇g‖ at u
    (importance factors α²), ``g`` the limit state there, ``iterations`` and
    ``evaluations`` (calls of the limit state, points), ``converged``, ``history``
    (β per iteration)."""

    u: np.ndarray
    beta: float
    p_form: float
    alpha: np.ndarray
    g: float
    iterations: int
    evaluations: int
    converged: bool
    history: list[float] = field(default_factory=list)


def gradient(fun: BatchFunction, u: np.ndarray, h: float, f0: float | None = None
             ) -> tuple[float, np.ndarray, int]:
    """Forward-difference gradient of ``fun`` at ``u`` with step ``h`` (in u units), the
    base point and the n shifted points evaluated as one batch: (f(u), ∇f, points)."""
    n = u.size
    pts = [u] if f0 is None else []
    for j in range(n):
        e = u.copy()
        e[j] += h
        pts.append(e)
    vals = np.asarray(fun(np.array(pts)), float)
    if f0 is None:
        f0, vals = float(vals[0]), vals[1:]
    return float(f0), (vals - f0) / h, len(pts)


def hlrf(g: BatchFunction, n: int, *, u0: np.ndarray | None = None, h: float = 1e-3,
         tol: float = 1e-4, maxiter: int = 50) -> FormResult:
    """The FORM design point of limit state ``g`` (negative = failure) in n standard-
    normal variables: the improved HL-RF iteration
    u ← (∇g·u − g) ∇g / ‖∇g‖², taken with an Armijo line search on the merit
    ½‖u‖² + c|g| (c > ‖u‖/‖∇g‖), from ``u0`` (default the origin).  Converges when
    the point moves less than ``tol`` and |g| is below ``tol`` × |g(0)|.
    """
    u = np.zeros(n) if u0 is None else np.asarray(u0, float).copy()
    evals = 0
    f, grad, k = gradient(g, u, h)
    evals += k
    g_ref = abs(f) if f != 0 else 1.0
    history = [float(np.linalg.norm(u))]
    converged = False
    it = 0
    for k_it in range(1, maxiter + 1):
        it = k_it
        gn2 = float(grad @ grad)
        if not gn2 > 0:
            break
        target = (float(grad @ u) - f) / gn2 * grad
        d = target - u
        c = 2.0 * max(float(np.linalg.norm(u)) / math.sqrt(gn2), 1.0)

        def merit(uu: np.ndarray, gg: float, _c: float = c) -> float:
            return 0.5 * float(uu @ uu) + _c * abs(gg)

        m0 = merit(u, f)
        step = 1.0
        while True:
            cand = u + step * d
            fc = float(np.asarray(g(cand[None, :]), float)[0])
            evals += 1
            if merit(cand, fc) <= m0 or step < 1e-3:
                break
            step *= 0.5
        moved = float(np.linalg.norm(cand - u))
        u = cand
        f, grad, k = gradient(g, u, h, f0=fc)
        evals += k
        history.append(float(np.linalg.norm(u)))
        if moved <= tol * max(1.0, float(np.linalg.norm(u))) and abs(f) <= tol * g_ref:
            converged = True
            break
    gnorm = float(np.linalg.norm(grad))
    alpha = -grad / gnorm if gnorm > 0 else np.zeros(n)
    beta = float(np.linalg.norm(u)) * (1.0 if float(alpha @ u) >= 0 else -1.0)
    return FormResult(u, beta, float(stats.norm.cdf(-beta)), alpha, f, it, evals, converged,
                      history)


@dataclass
class InverseFormResult:
    """The largest value of a function on the sphere ‖u‖ = β: ``u`` the point,
    ``value`` the function there, ``alpha`` the unit gradient direction (importance
    factors α²; positive where raising the input raises the value), ``gradient`` ∇f at
    u, ``iterations``, ``evaluations`` (points), ``converged``, ``history`` (value per
    iteration)."""

    u: np.ndarray
    value: float
    alpha: np.ndarray
    gradient: np.ndarray
    iterations: int
    evaluations: int
    converged: bool
    history: list[float] = field(default_factory=list)


def inverse_form(fun: BatchFunction, n: int, beta: float, *, h: float = 0.25,
                 tol: float = 1e-3, maxiter: int = 10, u0: np.ndarray | None = None
                 ) -> InverseFormResult:
    """The point of largest ``fun`` on the sphere ‖u‖ = ``beta`` (the performance
    measure approach of inverse FORM) by the advanced mean value iteration
    u ← β ∇f/‖∇f‖ with forward-difference gradients (step ``h``), the points of each
    gradient evaluated as one batch.  Stops when the direction turns by less than
    ``tol`` (radians) or after ``maxiter`` iterations; the best point seen is returned
    (AMV can cycle on strongly concave functions)."""
    if u0 is None:
        _f0, g0, evals = gradient(fun, np.zeros(n), h)
        u = beta * g0 / np.linalg.norm(g0) if np.linalg.norm(g0) > 0 else np.zeros(n)
    else:
        u = np.asarray(u0, float) * beta / max(float(np.linalg.norm(u0)), 1e-300)
        evals = 0
    best: tuple[float, np.ndarray, np.ndarray] | None = None
    history: list[float] = []
    converged = False
    it = 0
    for k_it in range(1, maxiter + 1):
        it = k_it
        f, gr, k = gradient(fun, u, h)
        evals += k
        history.append(f)
        if best is None or f > best[0]:
            best = (f, u.copy(), gr.copy())
        gn = float(np.linalg.norm(gr))
        if not gn > 0:
            break
        new = beta * gr / gn
        turn = math.acos(max(-1.0, min(1.0, float(new @ u) / (beta * beta))))
        u = new
        if turn < tol:
            converged = True
            f, gr, k = gradient(fun, u, h)
            evals += k
            history.append(f)
            if f > best[0]:
                best = (f, u.copy(), gr.copy())
            break
    assert best is not None
    f, u, gr = best
    gn = float(np.linalg.norm(gr))
    return InverseFormResult(u, f, gr / gn if gn > 0 else np.zeros(n), gr, it, evals,
                             converged, history)


# ------------------------------------------------------------------------------ sampling
def importance_sample(n_samples: int, shift: np.ndarray, seed: int | Sequence[int] = 0
                      ) -> tuple[np.ndarray, np.ndarray]:
    """``n_samples`` points from N(shift, I) (rows) and their likelihood ratios
    w = φ(u)/φ(u − shift) = exp(−u·shift + ½‖shift‖²).  Sample i is drawn from its own
    generator seeded by (seed, i): it is the same whatever n_samples."""
    shift = np.asarray(shift, float)
    base = np.array([np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i,)))
                     .standard_normal(shift.size) for i in range(n_samples)]
                    ).reshape(n_samples, shift.size)
    u = base + shift
    w = np.exp(-u @ shift + 0.5 * float(shift @ shift))
    return u, w


@dataclass(frozen=True)
class Estimate:
    """A failure probability estimate: ``p``, its standard error ``se``, coefficient of
    variation ``cov`` = se/p, the one-sided ``upper`` bound at ``confidence`` (normal
    approximation p + z·se), ``n`` samples and ``failures`` among them."""

    p: float
    se: float
    cov: float
    upper: float
    confidence: float
    n: int
    failures: int

    def as_dict(self) -> dict[str, Any]:
        return {"p_fail": self.p, "se": self.se, "cov": self.cov, "upper": self.upper,
                "confidence": self.confidence, "samples": self.n, "failures": self.failures}


def is_estimate(fails: np.ndarray, weights: np.ndarray, confidence: float = 0.95
                ) -> Estimate:
    """The importance-sampling estimate P = mean(w·1_fail) with its standard error
    (sample standard deviation of w·1_fail / √N), CoV and one-sided upper confidence
    bound; plain Monte Carlo is the case w = 1 (then the upper bound, when no sample
    fails, is the exact binomial one, 1 − (1 − confidence)^(1/N))."""
    fails = np.asarray(fails, bool)
    w = np.asarray(weights, float)
    n = fails.size
    if n == 0:
        return Estimate(math.nan, math.nan, math.nan, math.nan, confidence, 0, 0)
    y = np.where(fails, w, 0.0)
    p = float(y.mean())
    se = float(y.std(ddof=1) / math.sqrt(n)) if n > 1 else math.inf
    z = float(stats.norm.ppf(confidence))
    k = int(fails.sum())
    if k == 0:
        # no failure seen: plain Monte Carlo has the exact binomial bound; importance
        # sampling has none (the estimate resolves nothing), so the bound is infinite
        upper = (1.0 - (1.0 - confidence) ** (1.0 / n)) if np.all(w == 1.0) else math.inf
    else:
        upper = p + z * se
    return Estimate(p, se, se / p if p > 0 else math.inf, upper, confidence, n, k)


def survival_curve(critical: np.ndarray, weights: np.ndarray, designs: np.ndarray,
                   confidence: float = 0.95) -> list[Estimate]:
    """P(fail | d) for every design value d in ``designs``, from samples whose critical
    design value is ``critical`` (the sample fails iff d < critical; +inf: fails at
    every d) and likelihood ratios ``weights`` (all ones for plain Monte Carlo)."""
    c = np.asarray(critical, float)
    return [is_estimate(c > float(d), weights, confidence) for d in np.asarray(designs)]


def least_design(critical: np.ndarray, weights: np.ndarray, target: float,
                 confidence: float = 0.95, lower: float = -math.inf
                 ) -> tuple[float, Estimate] | None:
    """The least design value d ≥ ``lower`` whose upper confidence bound of P(fail | d)
    is at most ``target``, with that estimate; None when no d among the samples' critical
    values reaches it.  The bound only changes at the critical values, so they (and
    ``lower``) are the candidates, searched from the lowest."""
    c = np.asarray(critical, float)
    cand = np.unique(np.concatenate([[lower], c[np.isfinite(c) & (c >= lower)]]))
    for d in cand:
        est = is_estimate(c > d, weights, confidence)
        if est.upper <= target:
            return float(d), est
    return None


# ------------------------------------------------------------------------------ subsets
@dataclass
class SubsetResult:
    """A subset-simulation estimate of P[Y(U) > threshold]: ``p``, ``cov`` (the
    coefficient of variation with the chains taken as independent, a lower bound),
    ``levels`` (the intermediate thresholds), ``level_p`` (the conditional probability
    of each level), ``evaluations`` (points), ``acceptance`` (the Metropolis acceptance
    rate of each level)."""

    p: float
    cov: float
    levels: list[float]
    level_p: list[float]
    evaluations: int
    acceptance: list[float]


def subset_simulation(fun: BatchFunction, n: int, threshold: float, *,
                      n_level: int = 500, p0: float = 0.1, spread: float = 1.0,
                      max_levels: int = 12, seed: int = 0) -> SubsetResult:
    """P[Y(U) > ``threshold``], U ~ N(0, I_n), by subset simulation (Au and Beck 2001):
    ``n_level`` samples per level, each level's threshold the (1 − p0) quantile of the
    previous level's values, the next level grown from its seeds by the modified
    (component-wise) Metropolis algorithm with uniform proposals of half-width
    ``spread``.  The chains advance in lock step: each step's candidates are one batch
    of ``fun``."""
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((n_level, n))
    y = np.asarray(fun(u), float)
    evals = n_level
    n_seed = max(1, round(p0 * n_level))
    steps = max(1, n_level // n_seed)
    levels: list[float] = []
    level_p: list[float] = []
    acc: list[float] = []
    p = 1.0
    for _ in range(max_levels):
        order = np.argsort(-y, kind="stable")
        # the level between the n_seed-th and the next largest value: n_seed seeds lie
        # above it
        y_k = 0.5 * float(y[order[n_seed - 1]] + y[order[min(n_seed, len(y) - 1)]])
        if y_k >= threshold or len(levels) == max_levels - 1:
            frac = float(np.mean(y > threshold))
            level_p.append(frac)
            p *= frac
            break
        levels.append(y_k)
        seeds = order[:n_seed]
        frac = n_seed / n_level
        level_p.append(frac)
        p *= frac
        cu, cy = u[seeds].copy(), y[seeds].copy()
        us, ys = [cu.copy()], [cy.copy()]
        moved = 0
        for _s in range(steps - 1):
            cand = cu.copy()
            xi = cu + rng.uniform(-spread, spread, cu.shape)
            ratio = np.exp(-0.5 * (xi**2 - cu**2))
            take = rng.random(cu.shape) < np.minimum(1.0, ratio)
            cand[take] = xi[take]
            changed = np.any(cand != cu, axis=1)
            yc = cy.copy()
            if np.any(changed):
                yc[changed] = np.asarray(fun(cand[changed]), float)
                evals += int(changed.sum())
            ok = changed & (yc > y_k)
            cu[ok], cy[ok] = cand[ok], yc[ok]
            moved += int(ok.sum())
            us.append(cu.copy())
            ys.append(cy.copy())
        acc.append(moved / max(1, n_seed * (steps - 1)))
        u = np.concatenate(us)[:n_level]
        y = np.concatenate(ys)[:n_level]
    cov2 = sum((1 - q) / (q * n_level) for q in level_p if q > 0)
    return SubsetResult(p, math.sqrt(cov2) if p > 0 else math.inf, levels, level_p, evals,
                        acc)
