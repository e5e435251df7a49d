"""The package's layers import one way (import-linter contract in pyproject.toml).

model → kinematics → dynamics → energy → breaker → design → report → validate → CLI:
a module may import only from its own layer or below.  Result.plot's lazy delegation
to the report layer and the breaker subcommands of the CLI are the listed exceptions.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_layer_contract_is_kept() -> None:
    code = ("import sys; from importlinter.cli import lint_imports_command; "
            "sys.argv = ['lint-imports', '--config', sys.argv[1]]; "
            "sys.exit(lint_imports_command())")
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    run = subprocess.run([sys.executable, "-c", code, str(ROOT / "pyproject.toml")],
                         cwd=ROOT, capture_output=True, text=True, timeout=120, env=env)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-2000:]
    assert "1 kept, 0 broken" in run.stdout


def test_computation_does_not_import_the_report_layer() -> None:
    """Importing the computing packages loads neither matplotlib nor the report layer."""
    code = ("import sys, toggledyn, toggledyn.design, toggledyn.breaker; "
            "bad = [m for m in sys.modules if m.startswith(('matplotlib', 'pandas', "
            "'toggledyn.report'))]; print(bad); sys.exit(1 if bad else 0)")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr
