"""A rated operating sequence with a dead time and a CO on the reference breaker: the
sequence clock, the summary against the per-operation results, and the books of the
whole sequence re-derived here from the raw energy channels."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest

import toggledyn as td
from toggledyn.breaker.sequence import SequenceResult, run_sequence
from toggledyn.cli import main
from toggledyn.dynamics.coupled import CoupledSettings

RTOL = 1e-9  # the commands' default
FRICTION = "coupled"
BOOKS = 1e-6  # the books close to the integration tolerance


@pytest.fixture(scope="module")
def sq() -> SequenceResult:
    mech = td.load_model("vacuum-breaker")
    return run_sequence(mech, "O-0.3s-CO", friction=FRICTION,
                        settings=CoupledSettings(rtol=RTOL, atol=RTOL * 1e-3))


def _held(r: td.SimulationResult, k: int) -> float:
    """Energy in the elements at sample k, from the raw channels (J)."""
    return float(sum(v[k] for n, v in r.channels.items() if n.startswith("energy.element."))
                 + r.channels["energy.gravity"][k])


def test_operations_and_clock(sq: SequenceResult) -> None:
    o1, c, o2 = sq.steps
    assert [(s.step, s.part, s.letter) for s in sq.steps] == [
        (1, "O", "O"), (2, "CO", "C"), (2, "CO", "O")]
    assert not o1.breaker.closed
    assert c.breaker.closed
    assert c.breaker.latched
    assert not o2.breaker.closed
    assert o1.start_s == 0.0
    # the close 0.3 s after the first opening's run ended
    assert c.start_s == pytest.approx(float(o1.result.t[-1] - o1.result.t[0]) + 0.3, abs=1e-12)
    # the open command of the CO as soon as the close latched
    assert o2.start_s == pytest.approx(c.start_s + c.breaker.time_to_latched_s, abs=1e-12)
    assert 0.01 < c.breaker.time_to_latched_s < 0.05
    # that state was at rest: almost no kinetic energy left behind
    assert 0.0 <= o2.kinetic_at_command_J < 1e-6
    assert c.returned
    assert not o1.returned
    assert not o2.returned
    assert o2.result["body.shaft.angle"][0] == pytest.approx(
        c.result["body.shaft.angle"][-1], abs=1e-9)


def test_summary_is_the_sum_of_its_operations(sq: SequenceResult) -> None:
    rows = sq.rows()
    assert len(rows) == 3
    released = stored = lost = work = 0.0
    for row, s in zip(rows, sq.steps, strict=True):
        b, L = s.breaker, s.breaker.ledger
        closing = b.kind == "closing"
        assert row["time_s"] == (b.closing_time_s if closing else b.opening_time_s)
        assert row["speed_m_s"] == (b.contact_speed_at_touch_m_s if closing
                                    else b.opening_speed_m_s)
        assert row["latched"] == b.latched
        r_rel = sum(v for v in L.released.values() if v > 0)
        r_sto = sum(-v for v in L.released.values() if v < 0)
        r_lost = (sum(L.friction.values()) + sum(L.impacts.values()) + L.dampers
                  + sum(L.contacts.values()))
        assert row["released_J"] == pytest.approx(r_rel, rel=1e-14)
        assert row["stored_J"] == pytest.approx(r_sto, rel=1e-14)
        assert row["dissipated_J"] == pytest.approx(r_lost, rel=1e-14)
        # each operation's own books: what its elements released went into losses
        assert abs(r_rel - r_sto - r_lost - (sum(L.kinetic_end.values()) - L.kinetic_start)
                   ) <= BOOKS * r_rel
        released, stored, lost, work = (released + r_rel, stored + r_sto, lost + r_lost,
                                        work + s.return_work_J)
    tot = sq.totals()
    residuals = {
        "released_J": tot["released_J"] - released, "stored_J": tot["stored_J"] - stored,
        "dissipated_J": tot["dissipated_J"] - lost, "recharge_J": tot["recharge_J"] - work}
    print("summary - sum of operations (J):", residuals)
    assert max(abs(v) for v in residuals.values()) <= 1e-12 * released
    # by hand: the closing spring (tension, 10 kN/m, 1050 N at the closing's declared
    # start, the model's first operation) shortening by dL releases P dL - k dL^2 / 2
    c = sq.steps[1]
    L = c.result["spring.closing.length"]
    dL = float(L[0] - L[-1])
    e1 = 1050.0 * dL - 0.5 * 1e4 * dL**2
    released = c.breaker.ledger.paper().E1
    assert released == pytest.approx(e1, rel=1e-9)
    assert c.return_work_J > e1  # the recharge puts it back, and resets the trip latch


def test_books_of_the_whole_sequence_close(sq: SequenceResult) -> None:
    steps = sq.steps
    # from the raw channels: the motor's (return) work is every jump of the elements'
    # energy between one operation's end and the next one's start
    work = sum(_held(b.result, 0) - _held(a.result, -1) for a, b in itertools.pairwise(steps))
    held = _held(steps[-1].result, -1) - _held(steps[0].result, 0)
    lost = sum(s.breaker.ledger.total_losses for s in steps)
    kin = [(float(s.result["energy.kinetic"][0]), float(s.result["energy.kinetic"][-1]))
           for s in steps]
    dT = kin[-1][1] - kin[0][0] + sum(kin[k - 1][1] - kin[k][0] for k in range(1, len(kin)))
    residual = work - held - lost - dT
    scale = sum(_held(s.result, 0) - _held(s.result, -1) for s in steps if
                _held(s.result, 0) > _held(s.result, -1)) + work
    bk = sq.books()
    print(f"sequence books residual {residual:.3g} J (relative {abs(residual) / scale:.2e}); "
          f"books() {bk['residual_J']:.3g} J")
    assert abs(residual) <= BOOKS * scale
    assert bk["recharge_work_J"] == pytest.approx(work, rel=1e-12)
    assert bk["held_change_J"] == pytest.approx(held, rel=1e-12, abs=1e-12)
    assert bk["residual_J"] == pytest.approx(residual, abs=1e-9)
    assert bk["residual_rel"] <= BOOKS
    assert work > 30.0  # the recharge before the CO's close


def test_json_has_the_same_summary(sq: SequenceResult) -> None:
    d = json.loads(json.dumps(sq.as_dict()))
    assert [r["operation"] for r in d["summary"]["rows"]] == ["O", "C", "O"]
    for row, s in zip(d["summary"]["rows"], d["steps"], strict=True):
        assert row["start_s"] == s["start_s"]
        assert row["latched"] == s["latched"]
        assert row["released_J"] == pytest.approx(
            sum(v for v in s["ledger"]["released_J"].values() if v > 0), rel=1e-14)
    assert d["summary"]["totals"]["recharge_J"] == pytest.approx(
        sum(s["return_work_J"] for s in d["steps"]), rel=1e-14)
    assert d["recharge_time_s"] == 10.0
    assert math.isfinite(d["summary"]["books"]["residual_rel"])


def test_cli_prints_the_same_results(sq: SequenceResult, monkeypatch: pytest.MonkeyPatch,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    """The command's JSON and text carry the sequence result run_sequence returns (the
    simulation itself is the fixture's: no second run here)."""
    import toggledyn.breaker.sequence as seq

    monkeypatch.setattr(seq, "run_sequence", lambda *a, **k: sq)
    assert main(["sequence", "vacuum-breaker", "O-0.3s-CO", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    rows = d["summary"]["rows"]
    assert [(r["step"], r["part"], r["operation"]) for r in rows] == [
        (1, "O", "O"), (2, "CO", "C"), (2, "CO", "O")]
    assert rows[1]["latched"] is True
    assert rows[2]["start_s"] == pytest.approx(
        rows[1]["start_s"] + d["steps"][1]["time_to_latched_s"], abs=1e-12)
    tot = d["summary"]["totals"]
    assert tot["dissipated_J"] == pytest.approx(sum(r["dissipated_J"] for r in rows), rel=1e-14)
    assert np.isfinite(rows[2]["time_s"])
    assert main(["sequence", "vacuum-breaker", "O-0.3s-CO"]) == 0
    out = capsys.readouterr().out
    assert "summary of O-0.3s-CO" in out
    assert "--- step 2 (O of CO)" in out
    total = next(line for line in out.splitlines() if line.startswith("total"))
    assert float(total.split()[1]) == pytest.approx(tot["released_J"], abs=6e-4)
