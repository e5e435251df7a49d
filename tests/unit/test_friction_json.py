"""``toggledyn run MODEL --friction coupled|lagged|off --json`` and ``toggledyn torque``.

References: the model files themselves (joint names, read with tomllib), arithmetic on
the reported numbers (the total is the sum of the joints), the frictionless case (no
loss), the coupled scheme as a second method for the lagged one, and the sign of
friction's contribution to the quasi-static torque (friction can only add resistance).
"""

from __future__ import annotations

import json
import tomllib
from typing import Any

import pytest

import toggledyn as td
from toggledyn.cli import main

EXAMPLES = ("fourbar-toggle", "slider-crank-toggle")


def joint_names(name: str) -> set[str]:
    data = tomllib.loads(td.example_path(name).read_text(encoding="utf-8"))
    return set(data["joints"])


def _run_json(capsys: pytest.CaptureFixture[str], argv: list[str]) -> dict[str, Any]:
    assert main(argv) == 0
    out = capsys.readouterr().out
    return json.loads(out)


_summaries: dict[tuple[str, str], dict[str, Any]] = {}


def run_summary(capsys: pytest.CaptureFixture[str], name: str, friction: str) -> dict[str, Any]:
    """``toggledyn run NAME --friction FRICTION [--method rk4] --json``, parsed (each
    combination is run once per session)."""
    if (name, friction) not in _summaries:
        extra = ["--method", "rk4"] if friction == "lagged" else []
        _summaries[name, friction] = _run_json(
            capsys, ["run", name, "--friction", friction, *extra, "--json"])
    return _summaries[name, friction]


@pytest.mark.parametrize("friction", ["coupled", "lagged"])
@pytest.mark.parametrize("name", EXAMPLES)
def test_run_json_reports_friction_loss_per_joint(capsys: pytest.CaptureFixture[str],
                                                  name: str, friction: str) -> None:
    """Reference: the joint names of the model file; total = Σ joints (1e-12 relative);
    every joint of the example has μ = 0.15 and moves, so every loss is > 0; the books
    close (closure_residual_rel ≤ 1e-6 adaptive, ≤ 1e-4 for the lagged RK4 at the
    default dt = t_end/2000)."""
    s = run_summary(capsys, name, friction)
    loss = s["friction_loss_J"]
    assert set(loss) == joint_names(name) | {"total"}
    joints = [v for k, v in loss.items() if k != "total"]
    assert all(isinstance(v, float) and v > 0 for v in joints)
    assert loss["total"] == pytest.approx(sum(joints), rel=1e-12)
    assert isinstance(s["closure_residual_rel"], float)
    assert 0 <= s["closure_residual_rel"] <= (1e-4 if friction == "lagged" else 1e-6)
    assert s["settings"]["friction"] == friction
    # the engine rule of ``run``: the compiled tabulated engine, stepping RK4 with the
    # lagged friction, Dormand–Prince with the coupled one
    assert (s["settings"]["engine"], s["settings"]["integrator"]) == (
        ("tabulated", "kernel-rk4") if friction == "lagged" else ("tabulated", "kernel-dopri5"))
    assert s["status"] == "stop"


@pytest.mark.parametrize("name", EXAMPLES)
def test_run_json_lagged_agrees_with_coupled(capsys: pytest.CaptureFixture[str],
                                             name: str) -> None:
    """Reference: the coupled scheme (adaptive) as a second method: the lagged scheme's
    first-order error at the default RK4 step (5e-5 s fourbar, 1e-4 s slider-crank) is
    ≈ 1e-3 of the loss, so the totals agree to 5e-3 and per joint to 1e-2 relative."""
    c = run_summary(capsys, name, "coupled")["friction_loss_J"]
    lg = run_summary(capsys, name, "lagged")["friction_loss_J"]
    print(f"{name}: friction loss coupled {c['total']:.6g} J, lagged {lg['total']:.6g} J")
    assert lg["total"] == pytest.approx(c["total"], rel=5e-3)
    for k in c:
        assert lg[k] == pytest.approx(c[k], rel=1e-2), k


@pytest.mark.parametrize("name", EXAMPLES)
def test_run_json_friction_off_has_no_loss(capsys: pytest.CaptureFixture[str],
                                           name: str) -> None:
    """Reference: no friction, no loss — every joint and the total are exactly 0, and the
    conservative books close (≤ 1e-6); friction-off reaches the stop earlier than
    coupled (friction only slows the motion)."""
    s = run_summary(capsys, name, "off")
    loss = s["friction_loss_J"]
    assert set(loss) == joint_names(name) | {"total"}
    assert all(v == 0.0 for v in loss.values())
    assert isinstance(s["closure_residual_rel"], float)
    assert s["closure_residual_rel"] <= 1e-6
    assert s["settings"]["friction"] == "off"
    assert s["t_end_s"] < run_summary(capsys, name, "coupled")["t_end_s"]


def test_lagged_without_rk4_is_a_clear_error(capsys: pytest.CaptureFixture[str]) -> None:
    """Reference: the CLI contract — input errors print one line on stderr and exit with
    status 2; the line names the lagged scheme and the RK4 integrator it needs, and no
    JSON is printed."""
    code = main(["run", "fourbar-toggle", "--friction", "lagged", "--json"])
    cap = capsys.readouterr()
    assert code == 2
    assert cap.out == ""
    err = cap.err.strip()
    assert len(err.splitlines()) == 1
    assert err.startswith("toggledyn: error:")
    assert "lagged" in err
    assert "rk4" in err.lower()


@pytest.mark.parametrize("name", EXAMPLES)
def test_torque_json_friction_only_adds_resistance(capsys: pytest.CaptureFixture[str],
                                                   name: str) -> None:
    """Reference: friction opposes the motion, so the quasi-static torque needed along
    the motion direction d is never smaller with friction than without:
    d·τ_coupled(θ) ≥ d·τ_off(θ) at every position (equality where no joint is loaded —
    e.g. the slider-crank before the workpiece touches: its torsion spring is a couple
    balanced by the drive couple, so every pin reaction and hence all friction vanish —
    and strictly larger somewhere); the two inverse methods agree
    (methods_disagreement_rel ≤ 1e-9)."""
    off = _run_json(capsys, ["torque", name, "--friction", "off", "--n", "37", "--json"])
    on = _run_json(capsys, ["torque", name, "--friction", "coupled", "--n", "37", "--json"])
    assert off["theta"] == pytest.approx(on["theta"], abs=0)
    d = 1.0 if on["theta_to"] > on["theta_from"] else -1.0
    diff = [d * (a - b) for a, b in zip(on["torque"], off["torque"], strict=True)]
    scale = max(abs(v) for v in off["torque"])
    assert min(diff) >= -1e-12 * scale
    assert max(diff) > 0.01 * scale
    assert on["max_required_torque"] >= off["max_required_torque"]
    assert off["methods_disagreement_rel"] <= 1e-9
    assert on["methods_disagreement_rel"] <= 1e-9
