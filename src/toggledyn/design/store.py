"""The study file: an SQLite database into which a study's designs stream.

One row per finished design, committed as it finishes (WAL journal, so a reader can
look while the study runs and an interrupted study loses nothing that finished).
Rerunning the same study opens the same file and takes every finished design from it.
The file remembers the hash of the study definition it was made for; opening it for a
different definition is an error unless ``restart`` discards its rows.

Schema (``schema_version`` 1; documented in ``docs/studies.md``)::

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
            finished_utc TEXT)
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
import sqlite3
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from toggledyn.errors import ToggledynError

STORE_SCHEMA_VERSION = 1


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


def _dumps(d: Mapping[str, float]) -> str:
    return json.dumps({k: (None if isinstance(v, float) and math.isnan(v) else v)
                       for k, v in d.items()}, sort_keys=True)


def _loads(text: str | None) -> dict[str, float]:
    if not text:
        return {}
    return {k: (math.nan if v is None else float(v)) for k, v in json.loads(text).items()}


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
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._db = sqlite3.connect(str(self.path), timeout=30.0)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"{self.path}: not a usable study file ({exc})") from None
        try:
            self._init(definition_hash, definition, restart)
        except sqlite3.DatabaseError as exc:
            self._db.close()
            raise StoreError(f"{self.path}: not a usable study file ({exc})") from None
        self.definition_hash = definition_hash

    # ------------------------------------------------------------------ set-up
    def _init(self, definition_hash: str, definition: Mapping[str, Any], restart: bool) -> None:
        db = self._db
        tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if tables and "meta" not in tables:
            raise StoreError(f"{self.path} is an SQLite file but not a toggledyn study file")
        if "meta" in tables:
            meta = dict(db.execute("SELECT key, value FROM meta"))
            ver = int(meta.get("schema_version", "0"))
            if ver != STORE_SCHEMA_VERSION:
                raise StoreError(f"{self.path}: study-file schema version {ver}, this toggledyn "
                                 f"reads version {STORE_SCHEMA_VERSION}; use --restart or "
                                 "another --store path")
            old = meta.get("definition_hash")
            if old != definition_hash and not restart:
                raise StoreError(
                    f"{self.path} holds results of a different study definition (hash "
                    f"{str(old)[:12]}…, this study {definition_hash[:12]}…): the study file, "
                    "its model or its variables changed since.  Rerun with --restart "
                    "(restart=True) to discard the old results, or give another --store path")
            if restart:
                with db:
                    db.execute("DROP TABLE IF EXISTS designs")
                    db.execute("DROP TABLE IF EXISTS meta")
                tables = set()
        if not tables or "designs" not in tables:
            from toggledyn import __version__

            now = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
            with db:
                db.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
                db.execute(
                    "CREATE TABLE IF NOT EXISTS designs ("
                    "seq INTEGER PRIMARY KEY AUTOINCREMENT, key TEXT UNIQUE NOT NULL, "
                    "idx INTEGER, inputs TEXT NOT NULL, responses TEXT, status TEXT NOT NULL, "
                    "error TEXT, elapsed_s REAL, finished_utc TEXT)")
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
        """Close the database (everything put is already committed)."""
        self._db.close()

    def __len__(self) -> int:
        return int(self._db.execute("SELECT COUNT(*) FROM designs").fetchone()[0])

    def meta(self) -> dict[str, str]:
        return dict(self._db.execute("SELECT key, value FROM meta"))

    def set_meta(self, key: str, value: str) -> None:
        with self._db:
            self._db.execute("INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)",
                             (key, value))

    @staticmethod
    def _row(r: tuple[Any, ...]) -> Row:
        seq, key, idx, inputs, responses, status, error, elapsed = r
        return Row(key, idx, _loads(inputs), _loads(responses), status, error,
                   float(elapsed or 0.0), int(seq))

    _COLS = "seq, key, idx, inputs, responses, status, error, elapsed_s"

    def get(self, key: str) -> Row | None:
        """The finished design ``key``, or None."""
        r = self._db.execute(f"SELECT {self._COLS} FROM designs WHERE key = ?",
                             (key,)).fetchone()
        return None if r is None else self._row(r)

    def get_many(self, keys: Iterable[str]) -> dict[str, Row]:
        """The finished designs among ``keys``."""
        keys = list(keys)
        out: dict[str, Row] = {}
        for i in range(0, len(keys), 500):
            part = keys[i:i + 500]
            q = f"SELECT {self._COLS} FROM designs WHERE key IN ({','.join('?' * len(part))})"
            for r in self._db.execute(q, part):
                row = self._row(r)
                out[row.key] = row
        return out

    def rows(self) -> Iterator[Row]:
        """Every finished design in order of completion."""
        for r in self._db.execute(f"SELECT {self._COLS} FROM designs ORDER BY seq"):
            yield self._row(r)

    def put_many(self, rows: Iterable[Row]) -> None:
        """Store finished designs and commit (one transaction)."""
        now = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
        with self._db:
            self._db.executemany(
                "INSERT OR REPLACE INTO designs (key, idx, inputs, responses, status, error, "
                "elapsed_s, finished_utc) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                [(r.key, r.idx, _dumps(r.inputs), _dumps(r.responses), r.status, r.error,
                  r.elapsed_s, now) for r in rows])

    def put(self, row: Row) -> None:
        """Store one finished design and commit."""
        self.put_many([row])
