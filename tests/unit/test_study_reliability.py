"""Reliability-design studies and their estimators.

* FORM + importance sampling on linear limit states in normal variables, whose failure
  probability is Φ(−β) in closed form, at P ≈ 1e-4: 10 % relative error with 500
  samples (plain Monte Carlo needs about 1e6 for a 10 % coefficient of variation), and
  the reported standard error is the estimates' spread over repeated runs;
* on a nonlinear limit state with uniform, normal and tolerance inputs and a life drift
  at P ≈ 1e-2, the study's importance-sampling estimate agrees with brute-force Monte
  Carlo of the same closed form (numpy, in the test) within its interval;
* the optimum of a study with an analytic evaluator meets the target by the closed-form
  probability, and a design 1 % cheaper exceeds it;
* bad input is a StudyError naming the key.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import pytest
from scipy import stats

from toggledyn.design import reliability as rel
from toggledyn.design.study import StudyError, run_study, study_from_dict

REGISTRY = {"ok": ("", "1 if the design is above its critical value"),
            "energy": ("J", "an energy that grows with the design value")}

# ---------------------------------------------------------------- closed-form estimators


@pytest.mark.parametrize("n", [2, 6])
def test_form_and_importance_sampling_on_a_linear_limit_state(n: int) -> None:
    rng = np.random.default_rng(3)
    a = rng.normal(size=n)
    a /= np.linalg.norm(a)
    beta = 3.719  # Φ(−β) = 1.0e-4
    exact = float(stats.norm.cdf(-beta))
    scale = 7.0

    def g(us: np.ndarray) -> np.ndarray:  # negative = failure
        return scale * (beta - us @ a)

    form = rel.hlrf(g, n)
    assert form.converged
    assert abs(form.beta - beta) < 1e-6
    assert np.allclose(form.u, beta * a, atol=1e-5)
    assert np.allclose(form.alpha, a, atol=1e-6)  # −∇g/‖∇g‖
    assert form.evaluations < 30  # a linear limit state: one HL-RF step
    u, w = rel.importance_sample(500, form.u, seed=11)
    est = rel.is_estimate(g(u) < 0, w)
    assert abs(est.p - exact) / exact <= 0.10
    assert est.cov <= 0.12
    assert est.upper >= exact
    # plain Monte Carlo with the same 500 samples sees nothing
    u0, w0 = rel.importance_sample(500, np.zeros(n), seed=11)
    mc = rel.is_estimate(g(u0) < 0, w0)
    assert mc.failures == 0
    assert mc.p == 0.0
    # the samples plain Monte Carlo would need for the same 10 % CoV
    assert (1 - exact) / (exact * 0.10**2) > 1.9 * 500 * 1000


def test_reported_standard_error_is_the_spread_of_repeated_estimates() -> None:
    n, beta = 3, 3.719
    a = np.ones(n) / math.sqrt(n)
    exact = float(stats.norm.cdf(-beta))
    ps, ses = [], []
    for seed in range(40):
        u, w = rel.importance_sample(300, beta * a, seed=seed)
        est = rel.is_estimate(beta - u @ a < 0, w)
        ps.append(est.p)
        ses.append(est.se)
    ps_a = np.array(ps)
    assert abs(ps_a.mean() - exact) < 3 * ps_a.std(ddof=1) / math.sqrt(len(ps))
    assert 0.7 < ps_a.std(ddof=1) / np.mean(ses) < 1.4
    # the closed-form variance of importance sampling at the design point (linear g)
    rv = math.exp(beta**2) * stats.norm.cdf(-2 * beta) / exact**2 - 1
    assert 0.7 < ps_a.std(ddof=1) / (exact * math.sqrt(rv / 300)) < 1.4


def test_inverse_form_on_the_sphere() -> None:
    grad = np.array([3.0, -1.0, 0.5])

    def f(us: np.ndarray) -> np.ndarray:
        return 10.0 + us @ grad

    res = rel.inverse_form(f, 3, 3.0)
    assert math.isclose(res.value, 10.0 + 3.0 * np.linalg.norm(grad), rel_tol=1e-9)
    assert np.allclose(res.alpha, grad / np.linalg.norm(grad))

    # a curved function: the maximum on the sphere by brute force over its points
    def h(us: np.ndarray) -> np.ndarray:
        return us @ np.array([1.0, 0.5]) + 0.1 * us[:, 0] ** 2

    res = rel.inverse_form(h, 2, 2.0, h=1e-4, maxiter=50, tol=1e-8)
    t = np.linspace(0, 2 * np.pi, 200001)
    pts = 2.0 * np.column_stack([np.cos(t), np.sin(t)])
    assert res.value == pytest.approx(h(pts).max(), abs=1e-6)


def test_marginal_transforms_have_the_stated_distributions() -> None:
    z = np.random.default_rng(0).standard_normal(200_000)
    uni = rel.Marginal("uniform", 2.0, 5.0)
    x = uni.from_u(z)
    assert x.min() >= 2.0
    assert x.max() <= 5.0
    assert stats.kstest(x, stats.uniform(2.0, 3.0).cdf).pvalue > 1e-3
    tol = rel.Marginal("tolerance", 10.0, 0.5, "normal", 3.0)
    assert np.std(tol.from_u(z)) == pytest.approx(0.5 / 3.0, rel=1e-2)
    assert np.allclose(uni.to_u(uni.from_u(z[:100])), z[:100])


def test_survival_curve_and_least_design_on_known_critical_values() -> None:
    c = np.array([1.0, 2.0, 3.0, 4.0, np.inf])
    w = np.ones(5)
    curve = rel.survival_curve(c, w, np.array([0.5, 2.0, 3.5, 10.0]))
    assert [e.failures for e in curve] == [5, 3, 2, 1]  # fails iff d < critical
    # the least design whose bound p + z·sd(w·1)/√N is at most the target
    c = np.arange(1.0, 11.0)
    w = np.full(10, 0.01)

    def bound(d: float) -> float:
        y = np.where(c > d, w, 0.0)
        return float(y.mean() + stats.norm.ppf(0.95) * y.std(ddof=1) / math.sqrt(10))

    target = 0.5 * (bound(6.0) + bound(7.0))
    found = rel.least_design(c, w, target, lower=0.0)
    assert found is not None
    assert found[0] == 7.0
    assert found[1].upper == pytest.approx(bound(7.0))
    assert rel.least_design(c, w, 1e-9) is None  # never resolved: no failing sample left


# ---------------------------------------------------------------- studies (analytic)
SIG = {"m1": 0.006, "m2": 0.009}
OPS = 10_000


def _z(design: Mapping[str, float]) -> tuple[float, float, float]:
    z1 = (design["bodies.crank.mass"] - 0.06) / SIG["m1"]
    z2 = (design["bodies.coupler.mass"] - 0.09) / SIG["m2"]
    a = (design["@friction"] - 1.0) / (OPS / 1000)  # friction growth per 1000 operations
    return z1, z2, (a - 0.03) / 0.01


def linear_critical(design: Mapping[str, float]) -> dict[str, float]:
    """Succeeds above the critical stiffness 500 + 20 z1 + 15 z2 + 10 z3 (N/m)."""
    d = design["springs.drive.stiffness"]
    z1, z2, z3 = _z(design) if "@friction" in design else (
        (design["bodies.crank.mass"] - 0.06) / SIG["m1"],
        (design["bodies.coupler.mass"] - 0.09) / SIG["m2"], -3.0)
    return {"ok": float(d >= 500 + 20 * z1 + 15 * z2 + 10 * z3), "energy": 1e-3 * d}


def curved_critical(design: Mapping[str, float]) -> dict[str, float]:
    """A nonlinear critical value with a uniform (rocker mass) and a tolerance input."""
    d = design["springs.drive.stiffness"]
    z1 = (design["bodies.crank.mass"] - 0.06) / SIG["m1"]
    r = (design["bodies.rocker.mass"] - 0.06) / 0.02  # uniform on [0.06, 0.08] → [0, 1]
    mu = design["joints.A.mu"]
    crit = 500 + 30 * z1 + 4 * z1**2 + 60 * r**2 + 400 * (mu - 0.15)
    return {"ok": float(d >= crit), "energy": 1e-3 * d}


def _study(rd: Mapping[str, Any], uncertain: list[dict[str, Any]] | None = None,
           **top: Any) -> Any:
    data: dict[str, Any] = {
        "kind": "reliability-design", "model": "fourbar-toggle",
        "variables": [{"path": "springs.drive.stiffness", "lower": "300 N/m",
                       "upper": "900 N/m"}],
        "reliability_design": {
            "success": "ok", "objective": "energy", "operations": OPS, "tol": 0.05,
            "uncertain": uncertain if uncertain is not None else [
                {"path": "bodies.crank.mass", "distribution": "normal", "sd": "6 g"},
                {"path": "bodies.coupler.mass", "distribution": "normal", "sd": "9 g"}],
            **rd}}
    data.update(top)
    return study_from_dict(data, registry=REGISTRY)


def test_the_optimum_meets_the_target_and_a_cheaper_design_does_not() -> None:
    target = 1e-3
    study = _study({"target": target, "samples": 300, "seed": 4,
                    "friction_growth": {"distribution": "normal", "mean": 0.03,
                                        "sd": 0.01}})
    res = run_study(study, evaluator=linear_critical, workers=1)
    s = res.summary
    sigma = math.sqrt(20**2 + 15**2 + 10**2)

    def p_exact(d: float) -> float:
        return float(stats.norm.sf((d - 500) / sigma))

    opt = s["optimum"]
    assert opt["reached"]
    d = opt["design"]
    assert p_exact(d) <= target
    assert p_exact(0.99 * d) > target
    assert opt["upper"] <= target < s["optimum"]["cheaper"]["upper"]
    # inverse FORM is exact on a linear limit state: the design at β_t
    assert s["form"]["design"] == pytest.approx(500 + sigma * s["beta_target"], abs=0.2)
    imp = {r["input"]: r["importance"] for r in s["design_point"]}
    assert imp["bodies.crank.mass"] == pytest.approx(400 / sigma**2, abs=0.02)
    assert imp["friction_growth"] == pytest.approx(100 / sigma**2, abs=0.02)
    fg = next(r for r in s["design_point"] if r["input"] == "friction_growth")
    assert fg["value"] == pytest.approx(0.03 + 0.01 * s["beta_target"] * 10 / sigma, abs=2e-3)
    assert fg["factor_at_end_of_life"] == pytest.approx(1 + 10 * fg["value"])
    # the margin curve: monotone, and within its bounds of the closed form near the target
    ps = [r["p_fail"] for r in s["curve"]]
    assert all(b <= a for a, b in itertools.pairwise(ps))
    for r in s["curve"]:
        if 1e-4 < p_exact(r["design"]) < 1e-2:
            assert abs(r["p_fail"] - p_exact(r["design"])) <= 3.5 * r["se"]
    assert s["simulations"] < 4000


def test_agrees_with_brute_force_monte_carlo_at_one_percent() -> None:
    study = _study({"target": 1e-2, "samples": 300, "seed": 2, "operations": 0,
                    "curve_points": 25},
                   uncertain=[
                       {"path": "bodies.crank.mass", "distribution": "normal", "sd": "6 g"},
                       {"path": "bodies.rocker.mass", "distribution": "uniform",
                        "lower": "60 g", "upper": "80 g"},
                       {"path": "joints.A.mu", "distribution": "tolerance",
                        "tolerance": 0.03, "shape": "normal", "sigmas": 3}])
    res = run_study(study, evaluator=curved_critical, workers=1)
    s = res.summary
    # brute force of the same closed form
    rng = np.random.default_rng(123)
    n = 400_000
    z1 = rng.standard_normal(n)
    r = rng.random(n)
    mu = 0.15 + 0.01 * rng.standard_normal(n)
    crit = 500 + 30 * z1 + 4 * z1**2 + 60 * r**2 + 400 * (mu - 0.15)
    checked = 0
    for row in s["curve"]:
        p_mc = float(np.mean(crit > row["design"]))
        if 3e-3 < p_mc < 3e-2:
            se_mc = math.sqrt(p_mc * (1 - p_mc) / n)
            assert abs(row["p_fail"] - p_mc) <= 2.6 * math.hypot(row["se"], se_mc)
            checked += 1
    assert checked >= 2
    d = s["optimum"]["design"]
    assert float(np.mean(crit > d)) <= 1e-2


def test_resumes_from_the_study_file(tmp_path: Any) -> None:
    study = _study({"target": 1e-2, "samples": 40, "seed": 1})
    store = tmp_path / "r.sqlite"
    first = run_study(study, evaluator=linear_critical, workers=1, store=store)
    again = run_study(study, evaluator=linear_critical, workers=1, store=store)
    assert again.evaluated == 0
    assert again.reused == first.evaluated
    assert again.summary["optimum"]["design"] == first.summary["optimum"]["design"]
    model = tmp_path / "r-optimum.toml"
    assert model.is_file()
    import toggledyn as td

    m = td.load_model(model)
    from toggledyn.design.variables import get_value

    assert get_value(m, "springs.drive.stiffness") == pytest.approx(
        first.summary["optimum"]["design"])


@pytest.mark.parametrize(("change", "key"), [
    ({"reliability_design": {"target": 2.0}}, "reliability_design].target"),
    ({"reliability_design": {"confidence": 1.5}}, "reliability_design].confidence"),
    ({"reliability_design": {"samples": 3}}, "reliability_design].samples"),
    ({"reliability_design": {"colour": 1}}, "colour"),
    ({"reliability_design": {"uncertain": [{"path": "joints.Z.mu", "distribution":
                                            "normal", "sd": 0.01}]}}, "uncertain[0]"),
    ({"reliability_design": {"friction_growth": {"distribution": "normal"}}},
     "friction_growth"),
    ({"reliability_design": {"spring_relaxation": {"distribution": "uniform", "lower": 0.0,
                                                   "upper": 0.2}}}, "spring_relaxation"),
    ({"variables": [{"path": "springs.drive.stiffness"}]}, "variables[0]"),
    ({"variables": []}, "variables"),
])
def test_bad_input_names_the_key(change: Mapping[str, Any], key: str) -> None:
    base: dict[str, Any] = {
        "kind": "reliability-design", "model": "fourbar-toggle",
        "variables": [{"path": "springs.drive.stiffness", "lower": 300, "upper": 900}],
        "reliability_design": {"success": "ok", "objective": "energy", "operations": 10000,
                               "uncertain": [{"path": "bodies.crank.mass",
                                              "distribution": "normal", "sd": "6 g"}]}}
    for k, v in change.items():
        if k == "reliability_design":
            base[k] = {**base[k], **v}
        else:
            base[k] = v
    with pytest.raises(StudyError) as exc:
        study_from_dict(base, registry=REGISTRY)
    assert key in str(exc.value)


def test_summary_text_and_plots(tmp_path: Any) -> None:
    from toggledyn.report.study_plots import save_study_plots
    from toggledyn.study_cli import format_result

    study = _study({"target": 1e-2, "samples": 40, "seed": 1})
    res = run_study(study, evaluator=linear_critical, workers=1)
    text = "\n".join(format_result(res))
    opt = res.summary["optimum"]
    assert f"springs.drive.stiffness = {opt['shown']:.6g} N/m" in text
    assert f"P(fail)    {opt['p_fail']:.3g}" in text
    paths = save_study_plots(res, tmp_path)
    assert sorted(p.name for p in paths) == ["fourbar-toggle-design-point.png",
                                             "fourbar-toggle-margin-curve.png"]
    assert all(p.stat().st_size > 10_000 for p in paths)
    from toggledyn.report.html import study_report_html

    html = study_report_html(res)
    assert "margin curve at 10000 operations" in html
    assert "the reliability optimum" in html


def test_local_processes_and_an_interrupted_run_give_the_same_result(tmp_path: Any) -> None:
    study = _study({"target": 1e-2, "samples": 40, "seed": 5})
    ref = run_study(study, evaluator=linear_critical, workers=1)
    par = run_study(study, evaluator=linear_critical, workers=2)
    assert par.summary["optimum"] == ref.summary["optimum"]
    assert par.summary["curve"] == ref.summary["curve"]
    store = tmp_path / "s.sqlite"
    part = run_study(study, evaluator=linear_critical, workers=1, store=store, limit=50)
    assert not part.complete
    assert part.evaluated == 50
    rest = run_study(study, evaluator=linear_critical, workers=1, store=store)
    assert rest.complete
    assert rest.reused == 50
    assert rest.summary["optimum"].pop("model_file") == str(tmp_path / "s-optimum.toml")
    assert rest.summary["optimum"] == ref.summary["optimum"]


def test_the_bundled_study_loads_as_documented() -> None:
    from toggledyn.design.study import load_study
    from toggledyn.examples import example_path

    path = example_path("vacuum-breaker").parent / "studies" / "breaker-reliability-design.toml"
    study = load_study(path)
    cfg = study.config
    assert study.kind == "reliability-design"
    assert (cfg["target"], cfg["confidence"], cfg["operations"]) == (1e-4, 0.95, 10_000)
    assert [i.name for i in cfg["inputs"]] == [
        "springs.closing.preload", "springs.contact1.preload", "springs.contact2.preload",
        "springs.contact3.preload", "springs.opening.preload", "friction_growth",
        "spring_relaxation"]
    fg = next(i for i in cfg["inputs"] if i.name == "friction_growth").marginal
    assert (fg.kind, fg.a, fg.b) == ("normal", 0.03, 0.01)
    assert (study.variables[0].lower, study.variables[0].upper) == (1000.0, 1600.0)


def factor_critical(design: Mapping[str, float]) -> dict[str, float]:
    """Succeeds above the closing-energy factor 1 + 0.05 z (z: the opening spring's
    preload in standard deviations)."""
    z = (design["springs.opening.preload"] - 1600.0) / 48.0
    return {"latched": float(design["@closing_energy"] >= 1.0 + 0.05 * z),
            "closing_spring_energy_J": 40.0 * design["@closing_energy"]}


def test_the_model_file_of_a_closing_energy_optimum(tmp_path: Any) -> None:
    import toggledyn as td
    from toggledyn.design.variables import get_value

    study = study_from_dict({
        "kind": "reliability-design", "model": "vacuum-breaker",
        "variables": [{"path": "@closing_energy", "lower": 0.8, "upper": 1.6}],
        "set": {"springs.opening.stiffness": "110 kN/m"},
        "reliability_design": {"target": 1e-3, "samples": 60, "tol": 1e-3,
                               "uncertain": [{"path": "springs.opening.preload",
                                              "distribution": "normal", "sd": "3%"}]}})
    res = run_study(study, evaluator=factor_critical, workers=1, store=tmp_path / "b.sqlite")
    opt = res.summary["optimum"]
    # one normal input: the exact least factor at the bound is 1 + 0.05 Φ⁻¹(1 − P)
    assert opt["design"] >= 1.0 + 0.05 * stats.norm.isf(1e-3) - 1e-3
    m = td.load_model(opt["model_file"])
    ref = td.load_model("vacuum-breaker")
    assert get_value(m, "springs.closing.preload") == pytest.approx(1050.0 * opt["design"])
    assert get_value(m, "springs.closing.stiffness") == get_value(ref,
                                                                  "springs.closing.stiffness")
    assert get_value(m, "springs.opening.stiffness") == pytest.approx(110e3)  # the [set]
    assert get_value(m, "springs.opening.preload") == get_value(ref, "springs.opening.preload")


def test_model_file_of_a_group_instance_value(tmp_path: Any) -> None:
    """A design value that belongs to one instance of the model's [groups] table: the
    optimum's model file writes the groups out, with that instance's value changed."""
    study = study_from_dict({
        "kind": "reliability-design", "model": "vacuum-breaker",
        "variables": [{"path": "springs.contact1.preload", "lower": "1 kN", "upper": "2 kN"}],
        "reliability_design": {"target": 1e-2, "samples": 20, "success": "latched",
                               "uncertain": [{"path": "springs.opening.preload",
                                              "distribution": "normal", "sd": "3%"}]}})

    res = run_study(study, evaluator=contact_critical, workers=1,
                    store=tmp_path / "g.sqlite")
    opt = res.summary["optimum"]
    assert opt["reached"]
    import toggledyn as td
    from toggledyn.design.variables import get_value

    m = td.load_model(tmp_path / "g-optimum.toml")
    ref = td.load_model("vacuum-breaker")
    assert get_value(m, "springs.contact1.preload") == pytest.approx(opt["design"])
    assert get_value(m, "springs.contact2.preload") == get_value(ref, "springs.contact2.preload")
    assert "[groups]" in (tmp_path / "g-optimum.toml").read_text(encoding="utf-8")


def contact_critical(design: Mapping[str, float]) -> dict[str, float]:
    """Succeeds above a contact-spring preload of 1.4 kN + 30 N per σ of the opening
    spring (the contact springs are elements of the model's [groups.pole])."""
    z = (design["springs.opening.preload"] - 1600.0) / 48.0
    return {"latched": float(design["springs.contact1.preload"] >= 1400.0 + 30.0 * z),
            "closing_spring_energy_J": 40.0}


def test_subset_simulation_on_linear_and_curved_limit_states() -> None:
    beta, n = 3.719, 4
    a = np.array([1.0, 2.0, -1.0, 0.5])
    a /= np.linalg.norm(a)
    exact = float(stats.norm.sf(beta))
    runs = [rel.subset_simulation(lambda us: us @ a, n, beta, n_level=500, seed=s)
            for s in range(12)]
    ps = np.array([r.p for r in runs])
    # unbiased to within the spread of 12 runs; the spread is what the CoV says, give or
    # take the chains' correlation (the reported CoV takes them as independent)
    assert abs(ps.mean() - exact) < 3 * ps.std(ddof=1) / math.sqrt(len(ps))
    assert 0.1 < ps.std(ddof=1) / exact < 0.8
    assert all(len(r.levels) in (3, 4) for r in runs)  # levels at about 1e-1 … 1e-4
    assert runs[0].evaluations < 2500  # plain Monte Carlo: ~1e6 for a CoV of 0.1
    # a curved limit state: P[u1 + 0.1 u2² > 4] by 1-D quadrature over u2
    t = np.linspace(-12, 12, 20001)
    exact2 = float(np.trapezoid(stats.norm.pdf(t) * stats.norm.sf(4 - 0.1 * t**2), t))
    runs2 = [rel.subset_simulation(lambda us: us[:, 0] + 0.1 * us[:, 1] ** 2, 2, 4.0,
                                   n_level=500, seed=s) for s in range(12)]
    p2 = np.array([r.p for r in runs2])
    assert abs(p2.mean() - exact2) < 3 * p2.std(ddof=1) / math.sqrt(len(p2))


def test_subset_simulation_of_the_optimum_in_a_study() -> None:
    study = _study({"target": 1e-3, "samples": 100, "seed": 0, "subset_samples": 300,
                    "friction_growth": {"distribution": "normal", "mean": 0.03, "sd": 0.01}})
    ss = run_study(study, evaluator=linear_critical, workers=1).summary["subset_simulation"]
    exact = stats.norm.sf((ss["design"] - 500) / math.sqrt(20**2 + 15**2 + 10**2))
    # one run of subset simulation at 1e-3 scatters by about 50 % (17 seeds: mean ratio
    # 1.1, standard deviation 0.55): a factor 5 either way catches a wrong level or sign
    assert 0.2 < ss["p_fail"] / exact < 5
    assert len(ss["levels"]) == 2
    assert all(0.2 < a < 0.9 for a in ss["acceptance"])
