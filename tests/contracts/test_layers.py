"""The package's layers import one way (import-linter contract in pyproject.toml).

model → kinematics → dynamics → energy → breaker → design → report → validate → CLI:
a module may import only from its own layer or below.  Result.plot's lazy delegation
to the report layer and the breaker subcommands of the CLI are the listed exceptions.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def test_layer_contract_is_kept() -> None:
    exe = shutil.which("lint-imports")
    if exe is None:  # pragma: no cover - import-linter is in the test extras
        pytest.fail("import-linter is not installed: pip install '.[test]'")
    env = {"PYTHONPATH": str(ROOT / "src"), "PATH": str(Path(sys.executable).parent)}
    run = subprocess.run([exe, "--config", str(ROOT / "pyproject.toml")], cwd=ROOT,
                         capture_output=True, text=True, timeout=120, env=env)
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
