"""Compare two study files (SQLite, ``docs/studies.md``) design by design, exactly: the
stored inputs and responses (their JSON text), status, error and engine of every design
key, and the stored summary.  For checking that a change left every result unchanged to
the bit (issue 11), e.g. the first 300 samples of the bundled Monte Carlo run in each of
two checkouts with ``run_study(load_study(PATH), store="A.sqlite", limit=300)``, then

    python benchmarks/compare_study_files.py A.sqlite B.sqlite

Exits with status 1 when anything differs.
"""

from __future__ import annotations

import sqlite3
import sys
from typing import Any


def designs(path: str) -> dict[str, tuple[Any, ...]]:
    """key → (idx, inputs, responses, status, error, engine) of every stored design."""
    with sqlite3.connect(path) as db:
        return {r[0]: tuple(r[1:]) for r in db.execute(
            "SELECT key, idx, inputs, responses, status, error, engine FROM designs")}


def summary(path: str) -> str | None:
    """The stored summary (JSON text), or None."""
    with sqlite3.connect(path) as db:
        row = db.execute("SELECT value FROM meta WHERE key = 'summary'").fetchone()
    return None if row is None else str(row[0])


def main() -> None:
    a, b = sys.argv[1], sys.argv[2]
    da, db_ = designs(a), designs(b)
    only = sorted(set(da) ^ set(db_))
    differ = sorted(k for k in set(da) & set(db_) if da[k] != db_[k])
    same_summary = summary(a) == summary(b)
    print(f"{len(set(da) & set(db_))} designs in both files, {len(differ)} differ, "
          f"{len(only)} in one file only; summaries {'equal' if same_summary else 'differ'}")
    for k in differ[:5]:
        print(f"  {k}:\n    {da[k]}\n    {db_[k]}")
    if differ or only or not same_summary:
        sys.exit(1)


if __name__ == "__main__":
    main()
