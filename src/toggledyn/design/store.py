"""The study file: an SQLite database into which a study's designs stream.

One row per finished design, committed in batches while the study runs (every
``COMMIT_INTERVAL_S`` of :mod:`toggledyn.design.study`, and when the run ends for any
reason; WAL journal, so a reader can look while the study runs).
Rerunning the same study opens the same file and takes every finished design from it.
The file remembers the hash of the study definition it was made for; opening it for a
different definition is an error unless ``restart`` discards its rows.

One writer at a time: a :class:`StudyStore` holds an exclusive lock on ``PATH.lock``
(:mod:`filelock`, released when the store closes or its process ends), so a second
process on the same study file is refused instead of computing every design again.
A corrupt row or metadata value, a full disk or a damaged database raise
:class:`StoreError` naming the file (and the row); what was stored before stays.

Schema (``schema_version`` 2; documented in ``docs/studies.md``; a version-1 file is
upgraded in place on opening: its designs get an empty engine label)::

    meta(key TEXT PRIMARY KEY, value TEXT)
        schema_version, definition_hash, definition (JSON), kind, created_utc,
        toggledyn_version, summary (JSON, written when the study completes)
    designs(seq INTEGER PRIMARY KEY AUTOINCREMENT,  -- order of completion
            key TEXT UNIQUE NOT NULL,               -- stable design key
            idx INTEGER,                            -- sample / design index, or NULL
            inputs TEXT NOT NULL,                   -- JSON {variable: SI value}
            responses TEXT,                         -- JSON {name: value, null = NaN}
            status TEXT NOT NULL,                   -- 'ok' or 'failed'
            error TEXT,                             -- message of a failed design
            elapsed_s REAL,                         -- simulation time of the design
            finished_utc TEXT,
            engine TEXT)                            -- the engine that computed it
"""

from __future__ import annotations

import datetime as _dt
import errno
import json
import math
import os
import sqlite3
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from toggledyn.errors import ToggledynError

STORE_SCHEMA_VERSION = 2


class StoreError(ToggledynError, ValueError):
    """A study file that cannot be used for this study."""


@dataclass(frozen=True)
class Row:
    """One finished design as stored (inputs and responses SI; NaN for null)."""

    key: str
    idx: int | None
    inputs: dict[str, float]
    responses: dict[str, float]
    status: str
    error: str | None = None
    elapsed_s: float = 0.0
    seq: int = 0
    extra: dict[str, Any] = field(default_factory=dict)
    engine: str = ""  # the engine that computed the design ("" when not recorded)


def _dumps(d: Mapping[str, float]) -> str:
    return json.dumps({k: (None if isinstance(v, float) and math.isnan(v) else v)
                       for k, v in d.items()}, sort_keys=True)


def _loads(text: str | None) -> dict[str, float]:
    if not text:
        return {}
    data = json.loads(text)
    if not isinstance(data, dict):
        raise ValueError(f"expected a JSON object, got {type(data).__name__}")
    out = {}
    for k, v in data.items():
        if v is not None and (isinstance(v, bool) or not isinstance(v, int | float)):
            raise ValueError(f"{k!r} is {type(v).__name__} {str(v)[:40]!r}, not a number")
        out[str(k)] = math.nan if v is None else float(v)
    return out


def _full(exc: BaseException) -> bool:
    """Whether ``exc`` says the disk (or the database's quota) is full."""
    if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return True
    return isinstance(exc, sqlite3.OperationalError) and "full" in str(exc).lower()


class StudyStore:
    """An open study file.

    ``StudyStore(path, definition_hash, definition, restart=False)`` creates the file or
    opens an existing one made for the same definition; ``restart=True`` discards the
    rows of a file made for another (or the same) definition.  Use as a context manager
    or call :meth:`close`.
    """

    def __init__(self, path: str | os.PathLike[str], definition_hash: str,
                 definition: Mapping[str, Any], *, restart: bool = False) -> None:
        self.path = Path(path)
        if self.path.is_dir():
            raise StoreError(f"{self.path} is a folder; the study file is an SQLite file "
                             "(give a file name such as study.sqlite)")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise StoreError(f"cannot create the folder of the study file {self.path}: "
                             f"{exc.strerror or exc}") from None
        self._lock = self._acquire()
        try:
            self._db = sqlite3.connect(str(self.path), timeout=30.0)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")
        except sqlite3.DatabaseError as exc:
            self._lock.release()
            raise StoreError(f"{self.path}: not a usable study file ({exc})") from None
        try:
            self._init(definition_hash, definition, restart)
        except (sqlite3.DatabaseError, OSError) as exc:
            self.close()
            if _full(exc):
                raise StoreError(f"{self.path}: the disk is full ({exc}); free some space "
                                 "and rerun") from None
            raise StoreError(f"{self.path}: not a usable study file ({exc})") from None
        except BaseException:
            self.close()
            raise
        self.definition_hash = definition_hash

    def _acquire(self) -> Any:
        """The exclusive lock of this study file (``PATH.lock``), or StoreError."""
        from filelock import FileLock, Timeout

        lock = FileLock(str(self.path) + ".lock", timeout=0)
        try:
            lock.acquire()
        except Timeout:
            raise StoreError(
                f"{self.path} is in use by another running study (its lock "
                f"{self.path.name}.lock is held): wait for that run to finish, or give this "
                "run another study file with --store") from None
        except OSError as exc:
            raise StoreError(f"cannot lock the study file {self.path} "
                             f"({exc.strerror or exc}); give another --store path") from None
        return lock

    # ------------------------------------------------------------------ set-up
    def _init(self, definition_hash: str, definition: Mapping[str, Any], restart: bool) -> None:
        db = self._db
        tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if tables and "meta" not in tables:
            raise StoreError(f"{self.path} is an SQLite file but not a toggledyn study file")
        if restart and "meta" in tables:  # discard whatever the file holds
            with db:
                db.execute("DROP TABLE IF EXISTS designs")
                db.execute("DROP TABLE IF EXISTS meta")
            tables = set()
        if "meta" in tables:
            meta = dict(db.execute("SELECT key, value FROM meta"))
            try:
                ver = int(meta.get("schema_version", "0"))
            except (TypeError, ValueError):
                raise StoreError(
                    f"{self.path}: corrupt metadata: schema_version is "
                    f"{str(meta.get('schema_version'))[:40]!r}, not a number; use --restart "
                    "to discard the file's results, or another --store path") from None
            if ver == 1 and "designs" in tables:  # version 1: no engine column yet
                try:
                    with db:
                        db.execute("ALTER TABLE designs ADD COLUMN engine TEXT")
                        db.execute("UPDATE meta SET value = ? WHERE key = 'schema_version'",
                                   (str(STORE_SCHEMA_VERSION),))
                except (sqlite3.DatabaseError, OSError) as exc:
                    raise StoreError(f"{self.path}: cannot upgrade the study file from schema "
                                     f"version 1 ({exc}); use --restart or another --store "
                                     "path") from None
                ver = STORE_SCHEMA_VERSION
            if ver != STORE_SCHEMA_VERSION:
                raise StoreError(f"{self.path}: study-file schema version {ver}, this toggledyn "
                                 f"reads version {STORE_SCHEMA_VERSION}; use --restart or "
                                 "another --store path")
            old = meta.get("definition_hash")
            if old != definition_hash:
                raise StoreError(
                    f"{self.path} holds results of a different study definition (hash "
                    f"{str(old)[:12]}…, this study {definition_hash[:12]}…): the study file, "
                    "its model or its variables changed since.  Discard the old results "
                    "with --restart, or give another study file with --store")
        if not tables or "designs" not in tables:
            from toggledyn import __version__

            now = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
            with db:
                db.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
                db.execute(
                    "CREATE TABLE IF NOT EXISTS designs ("
                    "seq INTEGER PRIMARY KEY AUTOINCREMENT, key TEXT UNIQUE NOT NULL, "
                    "idx INTEGER, inputs TEXT NOT NULL, responses TEXT, status TEXT NOT NULL, "
                    "error TEXT, elapsed_s REAL, finished_utc TEXT, engine TEXT)")
                db.executemany("INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)", [
                    ("schema_version", str(STORE_SCHEMA_VERSION)),
                    ("definition_hash", definition_hash),
                    ("definition", json.dumps(definition, sort_keys=True, default=str)),
                    ("kind", str(definition.get("kind", ""))),
                    ("created_utc", now), ("toggledyn_version", __version__)])

    # ------------------------------------------------------------------ access
    def __enter__(self) -> StudyStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the database (everything put is already committed) and release the
        lock."""
        db = getattr(self, "_db", None)
        if db is not None:
            db.close()
        lock = getattr(self, "_lock", None)
        if lock is not None:
            lock.release()

    def __len__(self) -> int:
        return int(self._db.execute("SELECT COUNT(*) FROM designs").fetchone()[0])

    def meta(self) -> dict[str, str]:
        """The metadata table (key → text)."""
        return {str(k): v for k, v in self._query("SELECT key, value FROM meta")}

    def set_meta(self, key: str, value: str) -> None:
        try:
            with self._db:
                self._db.execute("INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)",
                                 (key, value))
        except (sqlite3.DatabaseError, OSError) as exc:
            what = "the disk is full" if _full(exc) else "the study file cannot be written"
            raise StoreError(f"{self.path}: {what} ({exc}) while storing the study's "
                             f"{key}; the designs stored are kept: rerun to finish") from None

    def _row(self, r: tuple[Any, ...]) -> Row:
        seq, key, idx, inputs, responses, status, error, elapsed, engine = r
        try:
            if status not in ("ok", "failed"):
                raise ValueError(f"status is {str(status)[:20]!r}, not 'ok' or 'failed'")
            if idx is not None and not isinstance(idx, int):
                raise ValueError(f"idx is {str(idx)[:20]!r}, not an integer")
            return Row(key, idx, _loads(inputs), _loads(responses), status, error,
                       float(elapsed or 0.0), int(seq), engine=str(engine or ""))
        except (ValueError, TypeError) as exc:  # json.JSONDecodeError is a ValueError
            raise StoreError(
                f"{self.path}: row {seq} (design key {str(key)[:16]}) is corrupt: {exc}; "
                "delete that row (sqlite3: DELETE FROM designs WHERE seq = "
                f"{seq}) to compute the design again, or discard the file's results with "
                "--restart") from None

    def _query(self, sql: str, params: Sequence[Any] = ()) -> list[tuple[Any, ...]]:
        try:
            return self._db.execute(sql, params).fetchall()
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"{self.path}: cannot read the study file ({exc}); use "
                             "--restart or another --store path") from None

    _COLS = "seq, key, idx, inputs, responses, status, error, elapsed_s, engine"

    def get(self, key: str) -> Row | None:
        """The finished design ``key``, or None."""
        rs = self._query(f"SELECT {self._COLS} FROM designs WHERE key = ?", (key,))
        return self._row(rs[0]) if rs else None

    def get_many(self, keys: Iterable[str]) -> dict[str, Row]:
        """The finished designs among ``keys``."""
        keys = list(keys)
        out: dict[str, Row] = {}
        for i in range(0, len(keys), 500):
            part = keys[i:i + 500]
            q = f"SELECT {self._COLS} FROM designs WHERE key IN ({','.join('?' * len(part))})"
            for r in self._query(q, part):
                row = self._row(r)
                out[row.key] = row
        return out

    def rows(self) -> Iterator[Row]:
        """Every finished design in order of completion."""
        for r in self._query(f"SELECT {self._COLS} FROM designs ORDER BY seq"):
            yield self._row(r)

    def put_many(self, rows: Iterable[Row]) -> None:
        """Store finished designs and commit (one transaction: all or none of them).

        A full disk or another failure of the file raises :class:`StoreError`; the
        designs stored before are kept, and a rerun computes only the rest."""
        now = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
        data = [(r.key, r.idx, _dumps(r.inputs), _dumps(r.responses), r.status, r.error,
                 r.elapsed_s, now, r.engine or None) for r in rows]
        try:
            with self._db:
                self._db.executemany(
                    "INSERT OR REPLACE INTO designs (key, idx, inputs, responses, status, "
                    "error, elapsed_s, finished_utc, engine) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    data)
        except (sqlite3.DatabaseError, OSError) as exc:
            kept = self._count_or_none()
            what = ("the disk is full" if _full(exc) else "the study file cannot be written")
            raise StoreError(
                f"{self.path}: {what} ({exc}) while storing {len(data)} finished "
                f"design(s); {'the' if kept is None else kept} designs stored before are "
                "kept: free some space (or fix the file) and rerun the same command to "
                "resume") from None

    def _count_or_none(self) -> int | None:
        try:
            return len(self)
        except sqlite3.DatabaseError:
            return None

    def put(self, row: Row) -> None:
        """Store one finished design and commit."""
        self.put_many([row])
