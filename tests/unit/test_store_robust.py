"""The study file under hostile conditions: corrupt rows and metadata are errors naming
the row; a full disk is a clear error that keeps what was stored; a second writer is
refused; interrupted writes leave no temporary files; SIGTERM ends the workers.
"""

from __future__ import annotations

import contextlib
import errno
import os
import signal
import sqlite3
import subprocess
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pytest

import toggledyn.design.study as study_mod
from toggledyn.design.store import Row, StoreError, StudyStore
from toggledyn.design.study import load_study, run_study, study_from_dict
from toggledyn.fileio import atomic_write

REGISTRY = {"y": ("", "response")}
DEFN = {"kind": "sweep", "x": 1}


def analytic(design: Mapping[str, float]) -> dict[str, float]:
    return {"y": (design["joints.A.mu"] - 0.2) ** 2}


def _sweep(n: int = 6) -> Any:
    return study_from_dict({
        "kind": "sweep", "model": "fourbar-toggle", "responses": ["y"],
        "variables": [{"path": "joints.A.mu", "lower": 0.05, "upper": 0.35, "n": n}]},
        registry=REGISTRY)


def _rows(n: int, start: int = 0) -> list[Row]:
    return [Row(f"k{i}", i, {"joints.A.mu": 0.1 * i}, {"y": float(i)}, "ok")
            for i in range(start, start + n)]


def test_corrupt_row_names_the_row(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    with StudyStore(path, "h", DEFN) as st:
        st.put_many(_rows(3))
    db = sqlite3.connect(path)
    with db:
        db.execute("UPDATE designs SET responses = '{\"y\": [1, 2' WHERE key = 'k1'")
        db.execute("UPDATE designs SET inputs = '{\"joints.A.mu\": \"abc\"}' WHERE key = 'k2'")
    db.close()
    with StudyStore(path, "h", DEFN) as st:
        assert st.get("k0") is not None
        assert st.get("k0").responses == {"y": 0.0}
        with pytest.raises(StoreError, match=r"row 2 \(design key k1\) is corrupt") as e:
            st.get("k1")
        assert "DELETE FROM designs WHERE seq = 2" in str(e.value)
        with pytest.raises(StoreError, match=r"row 3 \(design key k2\) is corrupt: "
                                             r"'joints.A.mu' is str 'abc', not a number"):
            st.get_many(["k0", "k2"])
        with pytest.raises(StoreError, match=r"row 2 \(design key k1\)"):
            list(st.rows())


def test_corrupt_metadata_and_not_a_database(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    with StudyStore(path, "h", DEFN):
        pass
    db = sqlite3.connect(path)
    with db:
        db.execute("UPDATE meta SET value = 'one' WHERE key = 'schema_version'")
    db.close()
    with pytest.raises(StoreError, match="corrupt metadata: schema_version is 'one'"):
        StudyStore(path, "h", DEFN)
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"not a database at all" * 100)
    with pytest.raises(StoreError, match="not a usable study file"):
        StudyStore(junk, "h", DEFN)
    with pytest.raises(StoreError, match="is a folder"):
        StudyStore(tmp_path, "h", DEFN)
    # the failed opens released their locks: the file opens again after a restart
    with StudyStore(path, "h", DEFN, restart=True) as st:
        assert len(st) == 0


class _FullDisk:
    """A connection whose writes fail as on a full disk; reads pass through."""

    def __init__(self, db: sqlite3.Connection, exc: BaseException) -> None:
        self._db, self._exc = db, exc

    def executemany(self, *a: Any) -> Any:
        raise self._exc

    def __getattr__(self, name: str) -> Any:
        return getattr(self._db, name)

    def __enter__(self) -> Any:
        return self._db.__enter__()

    def __exit__(self, *a: Any) -> Any:
        return self._db.__exit__(*a)


@pytest.mark.parametrize("exc", [OSError(errno.ENOSPC, "No space left on device"),
                                 sqlite3.OperationalError("database or disk is full")])
def test_disk_full_is_a_clear_error_and_keeps_what_was_stored(tmp_path: Path,
                                                              exc: BaseException) -> None:
    path = tmp_path / "s.sqlite"
    st = StudyStore(path, "h", DEFN)
    st.put_many(_rows(4))
    st._db = _FullDisk(st._db, exc)  # type: ignore[assignment]
    with pytest.raises(StoreError, match=r"the disk is full .* while storing 2 finished "
                                         r"design\(s\); 4 designs stored before are kept"):
        st.put_many(_rows(2, start=4))
    st.close()
    with StudyStore(path, "h", DEFN) as again:
        assert sorted(r.key for r in again.rows()) == ["k0", "k1", "k2", "k3"]


def test_disk_full_mid_study_keeps_the_finished_designs(tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch
                                                        ) -> None:
    """A full disk during a study: StoreError out of run_study; a rerun resumes from the
    designs stored before and computes only the rest."""
    study = _sweep(6)
    path = tmp_path / "s.sqlite"
    real = StudyStore.put_many
    calls = {"n": 0}

    def flaky(self: StudyStore, rows: Any) -> None:
        calls["n"] += 1
        if calls["n"] == 4:
            raise StoreError(f"{self.path}: the disk is full")
        real(self, rows)

    monkeypatch.setattr(StudyStore, "put_many", flaky)
    monkeypatch.setattr(study_mod, "COMMIT_INTERVAL_S", 0.0)  # a commit per design
    with pytest.raises(StoreError, match="disk is full"):
        run_study(study, evaluator=analytic, workers=1, store=path)
    monkeypatch.setattr(StudyStore, "put_many", real)
    again = run_study(study, evaluator=analytic, workers=1, store=path)
    assert (again.reused, again.evaluated) == (3, 3)
    assert [r.responses["y"] for r in again.records] == pytest.approx(
        [(0.05 + 0.06 * i - 0.2) ** 2 for i in range(6)])


def test_second_writer_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    code = ("import sys, time; from toggledyn.design.store import StudyStore; "
            f"s = StudyStore({str(path)!r}, 'h', {{'kind': 'sweep'}}); print('open', "
            "flush=True); time.sleep(30)")
    other = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert other.stdout is not None
        assert other.stdout.readline().strip() == "open"
        with pytest.raises(StoreError, match="in use by another running study"):
            StudyStore(path, "h", DEFN)
    finally:
        other.kill()
        other.wait()
    with StudyStore(path, "h", {"kind": "sweep"}) as st:  # the lock died with its process
        assert len(st) == 0
    with StudyStore(path, "h", {"kind": "sweep"}):  # and a closed store releases it
        pass


@pytest.mark.parametrize("exc", [KeyboardInterrupt, OSError(errno.ENOSPC, "No space")])
def test_interrupted_atomic_write_leaves_no_temporary_file(tmp_path: Path,
                                                           exc: Any) -> None:
    target = tmp_path / "out.csv"
    target.write_text("earlier\n")

    def write(tmp: str) -> None:
        Path(tmp).write_text("half")
        raise exc

    with pytest.raises(KeyboardInterrupt if exc is KeyboardInterrupt else OSError,
                       match=None if exc is KeyboardInterrupt else "cannot write .*out.csv"):
        atomic_write(target, write)
    assert [p.name for p in tmp_path.iterdir()] == ["out.csv"]
    assert target.read_text() == "earlier\n"


def test_sigterm_in_the_cli_removes_the_temporary_file(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch,
                                                       capsys: pytest.CaptureFixture[str]
                                                       ) -> None:
    from toggledyn import cli

    def slow_write(args: Any) -> int:
        """A command interrupted by SIGTERM while it writes a file."""

        def write(tmp: str) -> None:
            Path(tmp).write_text("partial")
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)  # the handler interrupts this

        atomic_write(tmp_path / "plot.png", write)
        return 0

    monkeypatch.setitem(cli.COMMANDS, "examples", (slow_write, cli._add_examples))
    t0 = time.perf_counter()
    assert cli.main(["examples"]) == 143
    assert time.perf_counter() - t0 < 4
    assert list(tmp_path.iterdir()) == []
    assert "terminated" in capsys.readouterr().err
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # restored after the run


def _children(pid: int) -> set[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return set()
    return {int(x) for x in text.split()}


@pytest.mark.skipif(sys.platform != "linux", reason="reads /proc")
def test_sigterm_ends_the_study_workers(tmp_path: Path) -> None:
    study = tmp_path / "long.toml"
    study.write_text('kind = "sweep"\nmodel = "fourbar-toggle"\nresponses = ["t_final_s"]\n'
                     '[simulation]\nfriction = "off"\n[[variables]]\n'
                     'path = "springs.drive.stiffness"\nlower = 400\nupper = 600\nn = 400\n',
                     encoding="utf-8")
    proc = subprocess.Popen([sys.executable, "-m", "toggledyn.cli", "study", str(study),
                             "--workers", "2", "--quiet"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        workers: set[int] = set()
        deadline = time.monotonic() + 60
        while len(workers) < 2 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.2)
            workers = _children(proc.pid)
        assert len(workers) >= 2, "the study started its worker processes"
        time.sleep(0.5)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 143
    assert "terminated" in err

    def alive() -> list[int]:
        out = []
        for p in workers:
            with contextlib.suppress(OSError):
                if Path(f"/proc/{p}/stat").read_text().split()[2] != "Z":
                    out.append(p)
        return out

    deadline = time.monotonic() + 5
    while alive() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert alive() == []
    s = load_study(study)  # the study file is intact, unlocked and holds finished designs
    with StudyStore(tmp_path / "long.sqlite", s.definition_hash, s.definition) as st:
        rows = list(st.rows())
    assert len(rows) < 400
    assert all(r.status == "ok" and r.responses["t_final_s"] > 0 for r in rows)


def test_engine_labels_are_stored_and_a_version_1_file_is_upgraded(tmp_path: Path) -> None:
    import sqlite3

    from toggledyn.design.store import STORE_SCHEMA_VERSION, Row, StudyStore

    path = tmp_path / "s.sqlite"
    with StudyStore(path, "h1", {"kind": "sweep"}) as st:
        st.put(Row("a", 0, {"x": 1.0}, {"y": 2.0}, "ok", engine="tabulated:geometry"))
    with StudyStore(path, "h1", {"kind": "sweep"}) as st:
        assert st.get("a").engine == "tabulated:geometry"
    # a file written by schema version 1 (no engine column) opens, upgraded in place
    old = tmp_path / "v1.sqlite"
    db = sqlite3.connect(old)
    with db:
        db.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT)")
        db.execute("CREATE TABLE designs (seq INTEGER PRIMARY KEY AUTOINCREMENT, key TEXT "
                   "UNIQUE NOT NULL, idx INTEGER, inputs TEXT NOT NULL, responses TEXT, "
                   "status TEXT NOT NULL, error TEXT, elapsed_s REAL, finished_utc TEXT)")
        db.executemany("INSERT INTO meta VALUES (?, ?)",
                       [("schema_version", "1"), ("definition_hash", "h1"), ("kind", "sweep")])
        db.execute("INSERT INTO designs (key, idx, inputs, responses, status) VALUES "
                   "('a', 0, '{\"x\": 1.0}', '{\"y\": 2.0}', 'ok')")
    db.close()
    with StudyStore(old, "h1", {"kind": "sweep"}) as st:
        row = st.get("a")
        assert row is not None
        assert row.responses == {"y": 2.0}
        assert row.engine == ""
        assert st.meta()["schema_version"] == str(STORE_SCHEMA_VERSION)
        st.put(Row("b", 1, {"x": 2.0}, {"y": 3.0}, "ok", engine="exact"))
        assert st.get("b").engine == "exact"
