"""Fit studies (kind ``fit``): parameters identified from measured curves.

The cheap model throughout is the bundled toggle clamp (one assembly, Coulomb friction
at four joints, a torsion spring, impacts and rest on the handle stop) on the tabulated
engine, its plunger travel ``point.plunger.C.x`` as the measured channel.  The
synthetic curves are the model's own at known parameter values (the table provider,
the one the fit reads — so a noise-free fit must return the known values to the
accuracy of the optimizer, not of the engines; the table provider itself is validated
against the exact provider in ``tests/validation/test_fit_channels.py``).  What the
tests check is independent of the code under test: the known values, the seeded noise
and its known standard deviation, a closed-form linear regression, and the premise of
the unidentifiable pair (checked by simulation in the test).
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import toggledyn as td
from toggledyn.design.fit import linearized_statistics
from toggledyn.design.study import StudyError, load_study, run_study, study_from_dict
from toggledyn.design.variables import get_value

K = "torsion_springs.handle_spring.stiffness"
TRUE = {K: 0.6, "@friction": 1.3}
T = np.arange(0.0, 0.2, 1e-3)  # 1 kHz, 0-200 ms: swing, impacts, chatter, rest at 94 ms
#: 2 kHz, 0-80 ms: the swing, the first impact and the rebound (half the kernel's steps)
T_SHORT = np.arange(0.0, 0.08, 5e-4)
SHORT = {"t_end": "80 ms"}
EXAMPLES = Path(td.example_path("toggle-clamp")).parent


def _write(path: Path, t: np.ndarray, x: np.ndarray, header: str = "t [s],x [m]") -> Path:
    path.write_text(header + "\n" + "\n".join(f"{a:.9g},{b:.12e}" for a, b in zip(t, x,
                                                                                 strict=True))
                    + "\n", encoding="utf-8")
    return path


def _study(files: list[dict[str, Any]], params: list[dict[str, Any]], *, rtol: float = 1e-8,
           fit: dict[str, Any] | None = None, sim: dict[str, Any] | None = None,
           **top: Any) -> Any:
    return study_from_dict({"kind": "fit", "model": "toggle-clamp",
                            "simulation": {"engine": "tabulated", "rtol": rtol, **(sim or {})},
                            "measured": files, "parameters": params,
                            "fit": {"profile_points": 0, **(fit or {})}, **top})


def _params(**start: float) -> list[dict[str, Any]]:
    out = [{"path": K, "lower": 0.2, "upper": 1.0}, {"path": "@friction", "lower": 0.3,
                                                     "upper": 2.0}]
    for p in out:
        if p["path"] in start:
            p["start"] = start[p["path"]]
    return out


def _clean(tmp_path: Path, values: dict[str, float], rtol: float, t: np.ndarray = T,
           sim: dict[str, Any] | None = None, **curve: Any) -> np.ndarray:
    """The model's travel at ``values`` on the clock t (the fit's own provider)."""
    dummy = _write(tmp_path / "dummy.csv", t, np.zeros_like(t))
    st = _study([{"file": str(dummy), "channel": "point.plunger.C.x", **curve}], _params(),
                rtol=rtol, sim=sim)
    sims, _meas, label = st.evaluator().simulate(values)
    assert label == "tabulated"
    return sims[0]


def test_noise_free_curve_recovers_the_parameters(tmp_path: Path) -> None:
    x = _clean(tmp_path, TRUE, 1e-10, T_SHORT, SHORT)
    f = _write(tmp_path / "clean.csv", T_SHORT, x)
    res = run_study(_study([{"file": str(f), "channel": "point.plunger.C.x"}], _params(),
                           rtol=1e-10, sim=SHORT), workers=1, progress=False)
    P = res.summary["parameters"]
    assert res.summary["converged"]
    for path, true in TRUE.items():
        assert P[path]["value"] == pytest.approx(true, rel=1e-6), path
    assert res.summary["rms"] < 1e-9
    assert res.summary["engine"] == "tabulated"
    assert res.summary["provider"] == ["table"]


def test_noisy_curves_cover_the_truth_at_the_nominal_rate(tmp_path: Path) -> None:
    """20 seeded noise draws (σ = 20 µm, the analyser's), each fitted: the true values
    lie inside the reported 95 % intervals about 19 times in 20 (at least 17: a
    binomial(20, 0.95) count falls below 17 with probability 1.6 %), and the reported
    standard errors agree with the spread of the 20 estimates.  The fits start at the
    true values to keep the test short (the optimum, not the path to it, sets the
    intervals); benchmarks/bench_fit.py --coverage repeats this on the reference breaker
    from the model's values."""
    sigma = 20e-6
    x = _clean(tmp_path, TRUE, 1e-8, T_SHORT, SHORT)
    rng = np.random.default_rng(1)
    inside = dict.fromkeys(TRUE, 0)
    est: dict[str, list[float]] = {p: [] for p in TRUE}
    se: dict[str, list[float]] = {p: [] for p in TRUE}
    s_res = []
    for k in range(20):
        f = _write(tmp_path / f"noisy{k}.csv", T_SHORT,
                   x + sigma * rng.standard_normal(len(T_SHORT)))
        res = run_study(_study([{"file": str(f), "channel": "point.plunger.C.x"}],
                               _params(**TRUE), fit={"fd_scheme": "forward"}, sim=SHORT),
                        workers=1, progress=False)
        P = res.summary["parameters"]
        s_res.append(math.sqrt(res.summary["residual_variance"]))
        for p, true in TRUE.items():
            inside[p] += P[p]["lower95"] <= true <= P[p]["upper95"]
            est[p].append(P[p]["value"])
            se[p].append(P[p]["stderr"])
    for p in TRUE:
        assert 17 <= inside[p] <= 20, (p, inside[p])
        ratio = float(np.std(est[p], ddof=1) / np.mean(se[p]))
        assert 0.6 < ratio < 1.5, (p, ratio)  # 19 d.o.f.: 95 % of ratios in [0.69, 1.31]
    assert np.mean(s_res) == pytest.approx(sigma, rel=0.05)  # the residual SD is the noise


def test_a_geometry_parameter_runs_on_tables_of_its_own(tmp_path: Path) -> None:
    """The plunger's mass changes the tables (I(θ)): each design gets tables of its own
    geometry (engine "tabulated:geometry"), and the fit still recovers it."""
    truth = {"bodies.plunger.mass": 0.35, "@friction": 1.3}
    dummy = _write(tmp_path / "d.csv", T_SHORT, np.zeros_like(T_SHORT))
    params = [{"path": "bodies.plunger.mass", "lower": 0.1, "upper": 0.6},
              {"path": "@friction", "lower": 0.3, "upper": 2.0}]
    st = _study([{"file": str(dummy), "channel": "point.plunger.C.x"}], params, rtol=1e-10,
                sim=SHORT)
    sims, _, label = st.evaluator().simulate(truth)
    assert label == "tabulated:geometry"
    f = _write(tmp_path / "g.csv", T_SHORT, sims[0])
    res = run_study(_study([{"file": str(f), "channel": "point.plunger.C.x"}], params,
                           rtol=1e-10, sim=SHORT), workers=1, progress=False)
    assert res.summary["engine"] == "tabulated:geometry"
    for path, true in truth.items():
        assert res.summary["parameters"][path]["value"] == pytest.approx(true, rel=1e-6)


def test_a_model_the_tables_refuse_is_fitted_on_the_exact_engine(tmp_path: Path) -> None:
    """The four-bar toggle with a second stop condition on θ' (never reached: the
    motion is the example's), which the tables do not model: the curve is declared to
    come from the exact engine, with the reason, when the study is loaded; its values
    are the simulation's own channel at the measured times (here without friction, to
    keep the test short).  The example itself (a θ condition) runs on the tables."""
    t = np.arange(0.0, 0.05, 1e-3)
    f = _write(tmp_path / "a.csv", t, np.zeros_like(t), header="t [s],angle [rad]")
    model = tmp_path / "fourbar-omega-stop.toml"
    model.write_text(td.example_path("fourbar-toggle").read_text(encoding="utf-8")
                     + '\n[[operations.stops]]\nname = "very fast"\noutput = "omega"\n'
                     'value = -1e5\ndirection = -1\n', encoding="utf-8")

    def fit_of(name: str) -> dict[str, object]:
        return {"kind": "fit", "model": name, "simulation": {"friction": "off"},
                "measured": [{"file": str(f), "channel": "body.rocker.angle",
                              "offset": False}],
                "parameters": [{"path": "springs.drive.stiffness", "lower": 300,
                                "upper": 800}]}
    assert study_from_dict(fit_of("fourbar-toggle")).config["measured"][0].provider == "table"
    st = study_from_dict(fit_of(str(model)))
    (c,) = st.config["measured"]
    assert c.provider == "exact"
    assert "very fast" in c.why
    assert "velocity" in c.why
    sims, _, label = st.evaluator().simulate({"springs.drive.stiffness": 500.0})
    assert label == "exact"
    res = td.simulate(td.load_model("fourbar-toggle"), friction="off",
                      integrator=td.Adaptive(rtol=1e-8, atol=1e-10, n_out=801))
    ref = np.interp(t, res.t, res.channels["body.rocker.angle"])
    assert np.max(np.abs(sims[0] - ref)) < 1e-6
    with pytest.raises(StudyError, match="tabulated engine cannot provide this curve"):
        study_from_dict({"kind": "fit", "model": str(model),
                         "simulation": {"engine": "tabulated"},
                         "measured": [{"file": str(f), "channel": "body.rocker.angle"}],
                         "parameters": [{"path": "springs.drive.stiffness", "lower": 300,
                                         "upper": 800}]})


def test_parameters_acting_through_their_product_are_flagged(tmp_path: Path) -> None:
    """The torsion spring's stiffness k and @closing_energy f in stiffness mode act only
    through k·f (the spring has a free angle): both are flagged as not identifiable."""
    st0 = _study([{"file": str(_write(tmp_path / "d.csv", T, np.zeros_like(T))),
                   "channel": "point.plunger.C.x"}], _params(), rtol=1e-8,
                 closing={"springs": ["handle_spring"], "mode": "stiffness"})
    ev = st0.evaluator()
    a = ev.simulate({K: 0.6, "@closing_energy": 1.0})[0][0]
    b = ev.simulate({K: 0.3, "@closing_energy": 2.0})[0][0]
    assert np.max(np.abs(a - b)) < 1e-12  # the premise: only the product acts
    f = _write(tmp_path / "prod.csv", T, a + 20e-6 * np.random.default_rng(3)
               .standard_normal(len(T)))
    st = _study([{"file": str(f), "channel": "point.plunger.C.x"}],
                [{"path": K, "lower": 0.2, "upper": 1.0, "start": 0.5},
                 {"path": "@closing_energy", "lower": 0.5, "upper": 2.0}],
                closing={"springs": ["handle_spring"], "mode": "stiffness"})
    res = run_study(st, workers=1, progress=False)
    P = res.summary["parameters"]
    assert abs(res.summary["correlation"][K]["@closing_energy"]) > 0.95
    for p in (K, "@closing_energy"):
        assert not P[p]["identifiable"], P[p]
        assert "correlation" in P[p]["verdict"] or "rank" in P[p]["verdict"]
    assert not res.summary["identifiable"]
    # the product itself is determined: k·f at the optimum is the true 0.6
    assert P[K]["value"] * P["@closing_energy"]["value"] == pytest.approx(0.6, rel=1e-3)


def test_bounds_are_respected(tmp_path: Path) -> None:
    """The true stiffness 0.6 lies above the upper bound 0.55: the estimate stops at
    the bound, says so, and no design outside the bounds is ever evaluated."""
    x = _clean(tmp_path, TRUE, 1e-8)
    f = _write(tmp_path / "c.csv", T, x)
    params = [{"path": K, "lower": 0.3, "upper": 0.55},
              {"path": "@friction", "lower": 0.3, "upper": 2.0}]
    res = run_study(_study([{"file": str(f), "channel": "point.plunger.C.x"}], params),
                    workers=1, progress=False)
    P = res.summary["parameters"]
    assert P[K]["value"] == pytest.approx(0.55, abs=1e-9)
    assert P[K]["at_bound"]
    assert "bound" in P[K]["verdict"]
    for r in res.records:
        assert 0.3 <= r.inputs[K] <= 0.55
        assert 0.3 <= r.inputs["@friction"] <= 2.0


def test_a_curve_outside_the_simulated_time_is_a_clear_error(tmp_path: Path) -> None:
    # a curve recorded in ms but labelled in s: 0-200 "s" against 300 ms of simulation
    f = _write(tmp_path / "in_ms.csv", T * 1e3 + 500.0, np.zeros_like(T))
    st = _study([{"file": str(f), "channel": "point.plunger.C.x"}], _params())
    with pytest.raises(StudyError) as exc:
        run_study(st, workers=1, progress=False)
    msg = str(exc.value)
    assert "in_ms.csv" in msg
    assert "does not overlap" in msg
    assert "time unit" in msg


def test_two_curves_at_two_spring_charges_share_the_parameters(tmp_path: Path) -> None:
    """The same clamping at two spring charges (free angle −30° and −40°): friction and
    stiffness fitted to both at once, recovered from noise-free curves."""
    low = {"torsion_springs.handle_spring.free_angle": "-40 deg"}
    x1 = _clean(tmp_path, TRUE, 1e-10, T_SHORT, SHORT)
    x2 = _clean(tmp_path, TRUE, 1e-10, T_SHORT, SHORT, set=low)
    assert np.max(np.abs(x1 - x2)) > 1e-3  # the two charges move differently
    f1 = _write(tmp_path / "a.csv", T_SHORT, x1)
    f2 = _write(tmp_path / "b.csv", T_SHORT, x2)
    res = run_study(_study([{"file": str(f1), "channel": "point.plunger.C.x"},
                            {"file": str(f2), "channel": "point.plunger.C.x", "set": low,
                             "weight": 2.0}], _params(), rtol=1e-10, sim=SHORT),
                    workers=1, progress=False)
    P = res.summary["parameters"]
    for path, true in TRUE.items():
        assert P[path]["value"] == pytest.approx(true, rel=1e-6), path
    assert [c["name"] for c in res.summary["curves"]] == ["a", "b"]


def test_linearized_statistics_match_linear_regression() -> None:
    """For a linear model r = A x − y the statistics are those of ordinary least
    squares, computed here by numpy's lstsq and the textbook formulas."""
    from scipy import stats

    rng = np.random.default_rng(7)
    s = np.linspace(0.0, 1.0, 40)
    A = np.c_[np.ones_like(s), s, s * s]
    y = A @ np.array([1.0, -2.0, 0.5]) + 0.05 * rng.standard_normal(len(s))
    x, *_ = np.linalg.lstsq(A, y, rcond=None)
    r = A @ x - y
    s2 = r @ r / (len(s) - 3)
    cov = s2 * np.linalg.inv(A.T @ A)
    out = linearized_statistics(A, r, x)
    se = np.sqrt(np.diag(cov))
    np.testing.assert_allclose(out["se"], se, rtol=1e-10)
    np.testing.assert_allclose(out["corr"], cov / np.outer(se, se), rtol=1e-9, atol=1e-12)
    tq = stats.t.ppf(0.975, len(s) - 3)
    np.testing.assert_allclose(out["upper"], x + tq * se, rtol=1e-12)
    # a duplicated column is rank-deficient: both flagged, infinite standard errors
    bad = linearized_statistics(np.c_[A[:, :2], A[:, 1]], r, np.array([1.0, 1.0, 1.0]))
    assert bad["rank"] == 2
    assert np.isinf(bad["se"][1])
    assert np.isinf(bad["se"][2])
    assert bad["reasons"][1]
    assert bad["reasons"][2]
    assert not bad["reasons"][0]


def test_json_text_and_fitted_model_file(tmp_path: Path, capsys: Any) -> None:
    """``toggledyn study FIT.toml --json``: the fit keys; the fitted model file loads and
    carries the estimates (the friction factor expanded into every joint's mu); a rerun
    resumes from the study file; the text summary and the HTML report."""
    from toggledyn.cli import main

    x = _clean(tmp_path, TRUE, 1e-8, T_SHORT, SHORT)
    _write(tmp_path / "clamp.csv", T_SHORT * 1e3, x * 1e3, header="t [ms],travel [mm]")
    (tmp_path / "clamp-fit.toml").write_text(
        'kind = "fit"\nmodel = "toggle-clamp"\n[simulation]\nengine = "tabulated"\n'
        'rtol = 1e-8\nt_end = "80 ms"\n'
        '[[measured]]\nfile = "clamp.csv"\nchannel = "point.plunger.C.x"\n'
        f'[[parameters]]\npath = "{K}"\nlower = 0.2\nupper = 1.0\n'
        '[[parameters]]\npath = "@friction"\nlower = 0.3\nupper = 2.0\n'
        '[fit]\nprofile_points = 3\n', encoding="utf-8")
    assert main(["study", str(tmp_path / "clamp-fit.toml"), "--json", "--quiet"]) == 0
    out = json.loads(capsys.readouterr().out)
    fit = out["fit"]
    for path in TRUE:
        p = fit["parameters"][path]
        assert set(p) >= {"value", "stderr", "lower95", "upper95", "unit"}
        assert p["value"] == pytest.approx(TRUE[path], rel=1e-5)
    assert fit["parameters"][K]["unit"] == "N*m/rad"
    assert fit["correlation"][K][K] == 1.0
    assert fit["converged"] is True
    assert fit["evaluations"] == out["designs_total"]
    assert fit["rms"] < 1e-8
    assert fit["max_abs"] >= fit["rms"]
    model_file = Path(fit["fitted_model"])
    assert model_file == tmp_path / "clamp-fit-fitted.toml"
    fitted = td.model_from_dict(tomllib.loads(model_file.read_text(encoding="utf-8")))
    assert get_value(fitted, K) == pytest.approx(fit["parameters"][K]["value"], rel=1e-12)
    base = td.load_model("toggle-clamp")
    factor = fit["parameters"]["@friction"]["value"]
    for j in base.joints:
        assert get_value(fitted, f"joints.{j.name}.mu") == pytest.approx(j.mu * factor,
                                                                          rel=1e-12)
    # the text summary: the table of estimates with their verdicts
    report = tmp_path / "fit.html"
    assert main(["study", str(tmp_path / "clamp-fit.toml"), "--quiet", "--report",
                 str(report), "--plot", str(tmp_path / "plots")]) == 0
    assert sorted(p.name for p in (tmp_path / "plots").iterdir()) == [
        "clamp-fit-correlation.png", "clamp-fit-fit.png", "clamp-fit-profile.png"]
    text = capsys.readouterr().out
    # the rerun resumes from the study file: nothing is simulated again
    assert f": 0 evaluated now, {out['designs_total']} from the study file" in text
    html = report.read_text(encoding="utf-8")
    assert "Measured and fitted" in html
    assert "the fitted parameters" in html
    assert "estimate" in text
    assert "identifiable" in text
    assert "Jacobian rank 2 of 2" in text


def test_bad_fit_input_names_the_key(tmp_path: Path) -> None:
    f = _write(tmp_path / "c.csv", T, np.zeros_like(T))
    with pytest.raises(StudyError, match=r"pole travel needs a model with a \[breaker\]"):
        _study([{"file": str(f), "channel": "pole:pole1"}], _params())
    with pytest.raises(StudyError, match=r"\[\[parameters\]\], not \[\[variables\]\]"):
        study_from_dict({"kind": "fit", "model": "toggle-clamp", "variables": [],
                         "measured": [{"file": str(f), "channel": "theta"}]})
    with pytest.raises(StudyError, match="needs at least one \\[\\[measured\\]\\]"):
        _study([], _params())
    ch = "point.plunger.C.x"
    with pytest.raises(StudyError, match="event_time"):
        _study([{"file": str(f), "channel": ch, "align": "impact"}], _params())
    with pytest.raises(StudyError, match="a fit parameter needs lower and upper"):
        _study([{"file": str(f), "channel": ch}], [{"path": K}])
    with pytest.raises(StudyError, match="is not a position"):
        _study([{"file": str(f), "channel": "omega"}], _params())
    with pytest.raises(StudyError, match="unknown key"):
        _study([{"file": str(f), "channel": ch, "colour": "red"}], _params())


def test_bundled_fit_study_loads() -> None:
    st = load_study(EXAMPLES / "studies" / "breaker-fit-closing.toml")
    (c,) = st.config["measured"]
    assert st.kind == "fit"
    assert c.provider == "table"
    assert len(c.t) == 501
    assert c.model_channel == "joint.guide1.coordinate"
    assert c.kind == "closing"
    assert [v.path for v in st.variables] == ["@friction", "springs.closing.preload",
                                              "dampers.dashpot.damping"]


def test_global_start_finds_the_basin(tmp_path: Path) -> None:
    """From a start far off (the lower bounds), differential evolution over the bounds
    first, then the local fit: the known values come back."""
    x = _clean(tmp_path, TRUE, 1e-10, T_SHORT, SHORT)
    f = _write(tmp_path / "g.csv", T_SHORT, x)
    res = run_study(_study([{"file": str(f), "channel": "point.plunger.C.x"}],
                           _params(**{K: 0.2, "@friction": 0.3}), rtol=1e-10, sim=SHORT,
                           fit={"global": "differential_evolution", "popsize": 4,
                                "maxiter": 2, "seed": 3}), workers=1, progress=False)
    su = res.summary
    assert su["global"] is not None
    assert [h["stage"] for h in su["history"]][:2] == ["start", "global"]
    for path, true in TRUE.items():
        assert su["parameters"][path]["value"] == pytest.approx(true, rel=1e-6), path


@pytest.mark.parametrize("name", ["vacuum-breaker", "toggle-clamp", "fourbar-toggle",
                                  "slider-crank-toggle"])
def test_model_writer_round_trips_the_bundled_models(name: str) -> None:
    from toggledyn.model.writer import dumps_toml

    data = tomllib.loads(td.example_path(name).read_text(encoding="utf-8"))
    assert tomllib.loads(dumps_toml(data, "a header\nof two lines")) == data


def test_fitted_model_of_a_grouped_element_is_written_out_in_full() -> None:
    """The reference breaker's poles are one [groups.pole]: a fitted value of pole 1's
    contact belongs to one instance, so the fitted file writes the groups out; it loads
    to the same model with the fitted values (the friction factor in every joint)."""
    from toggledyn.design.fit import fitted_model_text

    st = study_from_dict({"kind": "fit", "model": "vacuum-breaker", "operation": "close",
                          "measured": [{"file": "vacuum-breaker-close-travel.csv",
                                        "channel": "pole:pole1"}],
                          "parameters": [{"path": "contacts.fixed1.restitution",
                                          "lower": 0.2, "upper": 0.9},
                                         {"path": "@friction", "lower": 0.5, "upper": 2}]})
    values = {"contacts.fixed1.restitution": 0.45, "@friction": 1.25}
    summary = {"parameters": {p: {"value": v, "stderr": 0.01, "verdict": "identifiable"}
                              for p, v in values.items()}, "rms": 2e-5, "max_abs": 6e-5}
    text = fitted_model_text(st, values, summary)
    assert "\n[groups" not in text
    assert "written out" in text
    fitted = td.model_from_dict(tomllib.loads(text))
    base = td.load_model("vacuum-breaker")
    assert get_value(fitted, "contacts.fixed1.restitution") == 0.45
    assert get_value(fitted, "contacts.fixed2.restitution") == get_value(
        base, "contacts.fixed2.restitution")
    for j in base.joints:
        assert get_value(fitted, f"joints.{j.name}.mu") == pytest.approx(1.25 * j.mu,
                                                                          rel=1e-12)
    assert [b.name for b in fitted.bodies] == [b.name for b in base.bodies]
