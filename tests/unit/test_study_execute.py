"""Execution of studies: the study file resumes an interrupted study sample for sample
without recomputing finished designs; a changed definition is refused; failed designs
are stored, not fatal; local processes and a Dask cluster give the in-process answers.
"""

from __future__ import annotations

import math
import sqlite3
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pytest

from toggledyn.design.store import StoreError, StudyStore
from toggledyn.design.study import run_study, study_from_dict
from toggledyn.errors import ModelError

REGISTRY = {"y": ("", "response"), "z": ("", "sometimes undefined")}


def analytic(design: Mapping[str, float]) -> dict[str, float]:
    mu = design["joints.A.mu"]
    return {"y": (mu - 0.2) ** 2 + 0.1 * mu, "z": math.nan if mu > 0.25 else mu}


class Counting:
    """Counts its evaluations; raises KeyboardInterrupt at evaluation ``stop``."""

    def __init__(self, stop: int | None = None) -> None:
        self.calls = 0
        self.stop = stop

    def __call__(self, design: Mapping[str, float]) -> dict[str, float]:
        self.calls += 1
        if self.stop is not None and self.calls == self.stop:
            raise KeyboardInterrupt
        return analytic(design)


def _mc(n: int = 30) -> Any:
    return study_from_dict({
        "kind": "montecarlo", "model": "fourbar-toggle", "responses": ["y", "z"],
        "variables": [{"path": "joints.A.mu", "distribution": "uniform", "lower": 0.05,
                       "upper": 0.35}],
        "montecarlo": {"n": n, "seed": 11, "success": {"response": "y", "max": 0.03}}},
        registry=REGISTRY)


def _opt() -> Any:
    return study_from_dict({
        "kind": "optimize", "model": "fourbar-toggle", "responses": ["z"],
        "variables": [{"path": "joints.A.mu", "lower": 0.0, "upper": 0.5, "start": 0.4}],
        "optimize": {"objective": "y", "method": "COBYLA", "tol": 1e-8}}, registry=REGISTRY)


def _same(a: Any, b: Any) -> None:
    assert len(a.records) == len(b.records)
    for ra, rb in zip(a.records, b.records, strict=True):
        assert (ra.index, ra.key, ra.inputs, ra.status) == (rb.index, rb.key, rb.inputs,
                                                            rb.status)
        assert ra.responses.keys() == rb.responses.keys()
        for k, v in ra.responses.items():
            assert v == rb.responses[k] or (math.isnan(v) and math.isnan(rb.responses[k]))
    assert a.as_dict()["summary"] == b.as_dict()["summary"]


@pytest.mark.parametrize("make", [_mc, _opt])
def test_interrupted_study_resumes_sample_for_sample(make: Any, tmp_path: Path) -> None:
    study = make()
    full_ev = Counting()
    full = run_study(study, evaluator=full_ev, workers=1)
    store = tmp_path / "s.sqlite"
    with pytest.raises(KeyboardInterrupt):
        run_study(study, evaluator=Counting(stop=12), workers=1, store=store)
    with StudyStore(store, study.definition_hash, study.definition) as st:
        assert len(st) == 11  # every design that finished before the interruption
    again = Counting()
    resumed = run_study(study, evaluator=again, workers=1, store=store)
    assert again.calls == full_ev.calls - 11  # nothing finished is recomputed
    assert (resumed.evaluated, resumed.reused) == (full_ev.calls - 11, 11)
    _same(resumed, full)
    third = Counting()
    rerun = run_study(study, evaluator=third, workers=1, store=store)
    assert third.calls == 0
    assert rerun.reused == len(full.records)
    _same(rerun, full)


def test_limit_stops_and_rerun_completes(tmp_path: Path) -> None:
    study = _mc(25)
    store = tmp_path / "s.sqlite"
    part = run_study(study, evaluator=analytic, workers=1, store=store, limit=10)
    assert not part.complete
    assert part.evaluated == 10
    assert part.summary["incomplete"]
    assert part.summary["samples"] == 10
    rest = run_study(study, evaluator=analytic, workers=1, store=store)
    assert rest.complete
    assert (rest.evaluated, rest.reused) == (15, 10)
    _same(rest, run_study(study, evaluator=analytic, workers=1))


def test_study_file_schema_and_definition_check(tmp_path: Path) -> None:
    study = _mc(5)
    store = tmp_path / "s.sqlite"
    run_study(study, evaluator=analytic, workers=1, store=store)
    db = sqlite3.connect(store)
    assert db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    meta = dict(db.execute("SELECT key, value FROM meta"))
    assert meta["definition_hash"] == study.definition_hash
    assert meta["kind"] == "montecarlo"
    assert "summary" in meta
    rows = db.execute("SELECT idx, inputs, responses, status FROM designs ORDER BY idx").fetchall()
    assert [r[0] for r in rows] == list(range(5))
    assert all(r[3] == "ok" for r in rows)
    db.close()
    other = _mc(6)
    with pytest.raises(StoreError, match="different study definition"):
        run_study(other, evaluator=analytic, workers=1, store=store)
    ev = Counting()
    res = run_study(other, evaluator=ev, workers=1, store=store, restart=True)
    assert ev.calls == 6
    assert res.reused == 0
    (tmp_path / "junk.sqlite").write_bytes(b"not a database at all, really" * 10)
    with pytest.raises(StoreError, match="not a usable study file"):
        run_study(other, evaluator=analytic, workers=1, store=tmp_path / "junk.sqlite")


def test_failed_designs_are_stored_with_their_message(tmp_path: Path) -> None:
    calls = []

    def fragile(design: Mapping[str, float]) -> dict[str, float]:
        calls.append(1)
        if design["joints.A.mu"] > 0.3:
            raise ModelError("mu too large for this test", "joints.A")
        return analytic(design)

    study = study_from_dict({
        "kind": "sweep", "model": "fourbar-toggle", "responses": ["y", "z"],
        "variables": [{"path": "joints.A.mu", "values": [0.1, 0.2, 0.3, 0.4]}]},
        registry=REGISTRY)
    store = tmp_path / "s.sqlite"
    res = run_study(study, evaluator=fragile, workers=1, store=store)
    assert [r.status for r in res.records] == ["ok", "ok", "ok", "failed"]
    bad = res.records[-1]
    assert bad.error == "ModelError: joints.A: mu too large for this test"
    assert math.isnan(bad.get("y"))
    assert math.isnan(res.records[2].get("z"))  # undefined response: NaN
    assert res.summary["failed"] == 1
    n = len(calls)
    again = run_study(study, evaluator=fragile, workers=1, store=store)
    assert len(calls) == n  # failed designs are results too: not recomputed
    assert again.records[-1].error == bad.error
    assert math.isnan(again.records[2].get("z"))  # NaN survives the study file


def _real_sweep() -> Any:
    return study_from_dict({
        "kind": "sweep", "model": "fourbar-toggle", "simulation": {"friction": "off"},
        "responses": ["closed", "t_final_s", "energy_released_J", "peak_reaction_N"],
        "variables": [{"path": "springs.drive.stiffness", "lower": "400 N/m",
                       "upper": "700 N/m", "n": 3}]})


@pytest.fixture(scope="module")
def in_process() -> Any:
    return run_study(_real_sweep(), workers=1)


def test_local_processes_equal_in_process(in_process: Any) -> None:
    res = run_study(_real_sweep(), workers=2, chunk_size=1)
    assert res.runner == "2 local processes"
    _same(res, in_process)


def test_dask_cluster_equals_local(in_process: Any, tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        by_client = run_study(_real_sweep(), scheduler=client, store=tmp_path / "d.sqlite")
        assert by_client.runner.startswith("dask ")
        _same(by_client, in_process)
        by_address = run_study(_real_sweep(), scheduler=cluster.scheduler_address,
                               store=tmp_path / "e.sqlite")
        _same(by_address, in_process)
        # an analytic study through the cluster: the evaluator travels pickled
        mc = run_study(_mc(12), evaluator=analytic, scheduler=client, chunk_size=5)
        _same(mc, run_study(_mc(12), evaluator=analytic, workers=1))
    # worker processes: the model evaluator and the outcomes cross process boundaries
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        _same(run_study(_real_sweep(), scheduler=cluster.scheduler_address), in_process)


def test_progress_bar(capsys: pytest.CaptureFixture[str]) -> None:
    run_study(_mc(8), evaluator=analytic, workers=1, progress=True)
    err = capsys.readouterr().err
    assert "8/8" in err
    run_study(_mc(8), evaluator=analytic, workers=1, progress=False)
    assert capsys.readouterr().err == ""
