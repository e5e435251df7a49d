"""A trip-free CO as a step of an operating sequence: one run of
:func:`simulate_trip_free` from the close's declared start, ending with the contacts
open, one row of the summary table whose energy columns are that run's own books
(checked against the run's energy channels, not against the row code), and the books
of the whole sequence closed.  Kept short (about 6 s): an early trip (0.5 ms after
release) and the close's run cut to 6 ms — the contacts never touch, the collapsing
linkage still moves at the end (its kinetic energy is in the books)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import toggledyn as td
from toggledyn.breaker.sequence import TRIP_FREE, run_sequence


@pytest.fixture(scope="module")
def sequence():  # type: ignore[no-untyped-def]
    mech = td.load_model("vacuum-breaker")
    close = mech.operation(mech.breaker.closing)
    ops = tuple(replace(o, t_end=0.006) if o.name == close.name else o
                for o in mech.operations)
    return run_sequence(replace(mech, operations=ops), "CO@0.5ms")


def test_the_trip_free_step_is_one_run_ending_open(sequence) -> None:  # type: ignore[no-untyped-def]
    (step,) = sequence.steps
    assert (step.step, step.part, step.letter) == (1, "CO@0.5ms", TRIP_FREE)
    r = step.result
    assert r.settings["trip_free"]["tripped"] is True
    assert r.settings["trip_free"]["trip_time_s"] == pytest.approx(5e-4, rel=1e-12)
    assert [e.kind for e in r.events].count("trip") == 1
    # contacts open at the end: every pole's main contact carries no force there
    poles = td.load_model("vacuum-breaker").breaker.poles
    forces = [float(r.channels[f"contact.{p.touch}.force"][-1]) for p in poles]
    assert len(forces) == 3
    assert all(f <= 0.0 for f in forces)
    row = sequence.rows()[0]
    assert row["kind"] == "trip-free"
    assert row["parted"] is True
    assert row["latched"] is False
    assert row["trip_s"] == pytest.approx(5e-4, rel=1e-12)


def test_the_summary_row_is_the_runs_own_books(sequence) -> None:  # type: ignore[no-untyped-def]
    (step,) = sequence.steps
    r = step.result
    ch = r.channels
    row = sequence.rows()[0]
    # the losses, from the run's integrated loss channels
    lost = sum(float(ch[k][-1] - ch[k][0]) for k in ("energy.dissipated", "energy.friction",
                                                     "energy.impact", "energy.contact"))
    assert row["dissipated_J"] == pytest.approx(lost, rel=1e-9, abs=1e-9)
    # the energy the elements gave up less what they took: the fall of the held energy
    held = [k for k in ch if k.startswith("energy.element.")]
    fall = -sum(float(ch[k][-1] - ch[k][0]) for k in held)
    if "energy.gravity" in ch:
        fall -= float(ch["energy.gravity"][-1] - ch["energy.gravity"][0])
    assert row["released_J"] - row["stored_J"] == pytest.approx(fall, rel=1e-9, abs=1e-9)
    # released − stored = dissipated + kinetic rise (+ the rounding residual)
    dT = float(ch["energy.kinetic"][-1] - ch["energy.kinetic"][0])
    assert abs(fall - lost - dT) <= 1e-6
    assert sequence.totals()["dissipated_J"] == pytest.approx(row["dissipated_J"], rel=1e-15)
    books = sequence.books()
    assert abs(books["residual_J"]) <= 1e-6
    assert float(np.max(np.abs(ch["energy.closure"]))) <= 1e-6
