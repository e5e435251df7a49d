"""Trip-free steps in the rated-sequence grammar (``CO@10ms``, ``CO@5mm``): parsed with
their trip instant, every malformed token refused naming it and the fix, and the
recharge a trip-free CO needs checked before anything runs (no simulation here)."""

from __future__ import annotations

import pytest

import toggledyn as td
from toggledyn.breaker.sequence import TRIP_FREE, _flatten, parse_sequence, run_sequence
from toggledyn.errors import ModelError


@pytest.mark.parametrize(("text", "texts", "trips"), [
    ("O-0.3s-CO@10ms", ["O", "CO@10ms"], [None, ("time", 0.010)]),
    ("O-0.3s-CO@5mm-3min-CO", ["O", "CO@5mm", "CO"], [None, ("travel", 0.005), None]),
    ("co @ 2.5 ms", ["CO@2.5 ms"], [("time", 0.0025)]),
    ("CO@0ms-15s-CO", ["CO@0ms", "CO"], [("time", 0.0), None]),
])
def test_trip_free_steps_parse(text: str, texts: list[str],
                               trips: list[tuple[str, float] | None]) -> None:
    plan = parse_sequence(text)
    assert [p.text for p in plan] == texts
    assert all(p.operation == ("O" if t == "O" else "CO") for p, t in zip(plan, texts,
                                                                          strict=True))
    for p, want in zip(plan, trips, strict=True):
        if want is None:
            assert p.trip is None
        else:
            assert (p.trip.kind, p.trip.value) == (want[0], pytest.approx(want[1], rel=1e-12))


def test_a_trip_free_co_is_one_run_and_leaves_the_breaker_open() -> None:
    plan = parse_sequence("O-0.3s-CO@10ms-3min-CO")
    assert [c for _, c in _flatten(plan)] == ["O", TRIP_FREE, "C", "O"]
    with pytest.raises(ModelError, match=r"step 3 'O': the breaker is open"):
        parse_sequence("O-0.3s-CO@10ms-O")


@pytest.mark.parametrize(("text", "named", "fix"), [
    ("O-CO@", "'CO@': the trip instant after '@' is missing", "'CO@10ms'"),
    ("O-CO@abc", "'CO@abc': cannot read the trip instant 'abc'", "'5mm'"),
    ("O-C@10ms", "'C@10ms': only a CO takes a trip instant", "'CO@10ms'"),
    ("C-O@3ms", "'O@3ms': only a CO takes a trip instant", "'CO@5mm'"),
    ("O-CO@-5ms", "'CO@-5ms': a negative trip instant", "zero or more"),
    ("O-CO@10kg", "'CO@10kg': cannot read the trip instant", "'10ms'"),
])
def test_malformed_trip_tokens_name_the_token_and_the_fix(text: str, named: str,
                                                          fix: str) -> None:
    with pytest.raises(ModelError) as exc:
        parse_sequence(text)
    msg = str(exc.value)
    assert named in msg
    assert fix in msg


def test_trip_beyond_the_close_and_the_tabulated_engine_are_refused_before_running() -> None:
    mech = td.load_model("vacuum-breaker")
    assert mech.operation(mech.breaker.closing).t_end == pytest.approx(0.050)
    with pytest.raises(ModelError, match=r"step 2 'CO@80ms': the trip at 80 ms after release "
                                         r"lies at or after the end of the close's run"):
        run_sequence(mech, "O-0.3s-CO@80ms")
    with pytest.raises(ModelError, match=r"coupled engine only"):
        run_sequence(mech, "CO@1ms", engine="tabulated")


def test_a_trip_free_co_needs_the_recharge_like_a_close() -> None:
    mech = td.load_model("vacuum-breaker")
    assert mech.breaker.recharge_time == pytest.approx(10.0)
    # the recharge after the trip-free CO is not complete 1 s later: refused before the run
    with pytest.raises(ModelError, match=r"step 2 'CO'.*recharges in 10 s.*from the closing "
                                         r"of step 1"):
        run_sequence(mech, "CO@1ms-1s-CO")
    with pytest.raises(ModelError, match=r"step 2 'CO@2ms'.*recharges in 10 s"):
        run_sequence(mech, "CO-1s-CO@2ms")
