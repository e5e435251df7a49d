"""The rated-sequence grammar: dead times with units, CO, and every bad string refused
with a message naming the token and the fix (no simulation runs here)."""

from __future__ import annotations

from dataclasses import replace

import pytest

import toggledyn as td
from toggledyn.breaker.sequence import parse_sequence, run_sequence
from toggledyn.cli import main
from toggledyn.errors import ModelError


@pytest.mark.parametrize(("text", "ops", "dead"), [
    ("O-0.3s-CO-3min-CO", ["O", "CO", "CO"], [0.0, 0.3, 180.0]),
    ("CO-15s-CO", ["CO", "CO"], [0.0, 15.0]),
    ("O-3min-CO-3min-CO", ["O", "CO", "CO"], [0.0, 180.0, 180.0]),
    ("O-C-O", ["O", "C", "O"], [0.0, 0.0, 0.0]),
    ("o - 300 ms - co", ["O", "CO"], [0.0, 0.3]),
    ("O \u2013 0.3 s \u2013 CO \u2013 3 min \u2013 CO", ["O", "CO", "CO"], [0.0, 0.3, 180.0]),
    ("C-0s-O", ["C", "O"], [0.0, 0.0]),
    ("O-2.5e-1s-C", None, None),  # an exponent's '-' is a separator: refused below
])
def test_parses(text: str, ops: list[str] | None, dead: list[float] | None) -> None:
    if ops is None:
        with pytest.raises(ModelError):
            parse_sequence(text)
        return
    plan = parse_sequence(text)
    assert [p.operation for p in plan] == ops
    assert [p.dead_time_s for p in plan] == pytest.approx(dead, rel=1e-15)
    assert [p.index for p in plan] == list(range(1, len(ops) + 1))


@pytest.mark.parametrize(("text", "named", "fix"), [
    ("O--C", "empty step after 'O'", "'O-0.3s-C'"),
    ("O-0.3-CO", "'0.3' has no unit", "'0.3s'"),
    ("X", "unknown step 'X'", "O, C and CO"),
    ("O--0.3s-CO", "negative dead time '-0.3s'", "zero or more"),
    ("O-0.3h-CO", "unit 'h'", "ms, s, min"),
    ("O-0.3s-3min-CO", "two dead times in a row", "one dead time"),
    ("0.3s-CO", "starts with the dead time '0.3s'", "starts with an operation"),
    ("O-0.3s", "ends with the dead time '0.3s'", "ends with an operation"),
    ("O-O", "step 2 'O'", "needs it closed"),
    ("C-0.3s-CO", "step 2 'CO'", "needs it open"),
    ("O-t-CO", "unknown step 't'", "give their values"),
    ("", "empty", "O, C or CO"),
])
def test_bad_sequences_name_the_token_and_the_fix(text: str, named: str, fix: str) -> None:
    with pytest.raises(ModelError) as exc:
        parse_sequence(text)
    msg = str(exc.value)
    assert named in msg
    assert fix in msg
    assert msg.startswith("sequence:")


def test_cli_refuses_a_bad_sequence_before_reading_the_model(
        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sequence", "no-such-model.toml", "O-0.3-CO"]) == 2
    err = capsys.readouterr().err
    assert "'0.3' has no unit" in err
    assert "Traceback" not in err


def test_dead_time_shorter_than_the_recharge_is_an_error_naming_the_step() -> None:
    mech = td.load_model("vacuum-breaker")
    assert mech.breaker.recharge_time == 10.0  # declared in the reference model
    slow = replace(mech, breaker=replace(mech.breaker, recharge_time=20.0))
    with pytest.raises(ModelError) as exc:  # refused before anything is simulated
        run_sequence(slow, "CO-15s-CO")
    msg = str(exc.value)
    assert "step 2 'CO' after the dead time '15s'" in msg
    assert "recharges in 20 s" in msg
    # at most 15 s + the runs' t_end (50 ms close, 60 ms open) pass: lengthen by >= 4.89 s
    assert "at least 4.89 s" in msg
    with pytest.raises(ModelError, match=r"step 3 'C' after the dead time '5s'"):
        run_sequence(mech, "C-O-5s-C")


def test_recharge_time_in_the_model_file(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from toggledyn.examples import example_path

    text = example_path("vacuum-breaker").read_text(encoding="utf-8")
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('recharge_time = "10 s"', 'recharge_time = "10 mm"'),
                   encoding="utf-8")
    with pytest.raises(ModelError, match=r"breaker\.recharge_time"):
        td.load_model(bad)
    neg = tmp_path / "neg.toml"
    neg.write_text(text.replace('recharge_time = "10 s"', 'recharge_time = "-1 s"'),
                   encoding="utf-8")
    with pytest.raises(ModelError, match=r"recharge_time"):
        td.load_model(neg)
