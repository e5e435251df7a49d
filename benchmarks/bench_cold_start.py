"""The first command after a fresh install (issue 11: at most 20 s, compile included).

Builds the package's wheel from a clean copy of this checkout twice — as ``pip install .`` builds it
(the kernel compiled into the package, :mod:`toggledyn.precompile`) and with
``TOGGLEDYN_PRECOMPILE=0`` (no machine code in the package) — installs each into a
fresh virtual environment (the dependencies from pip's cache or the index) and times,
in each, the first and the second ``toggledyn close vacuum-breaker`` (dynamic margin
included, wall time) and prints what the first one said on stderr.  The wheel builds'
wall times are printed too (what the compile costs the install).

    python benchmarks/bench_cold_start.py [--keep DIR]

Takes several minutes (two builds, two environments, one compile in the command).
The machine may be shared: the figures are wall times of one run each.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COMMAND = ["close", "vacuum-breaker"]


def _timed(cmd: list[str], env: dict[str, str], cwd: Path) -> tuple[float, str]:
    t0 = time.perf_counter()
    out = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({out.returncode}):\n{out.stderr[-3000:]}")
    return wall, out.stderr


def _case(label: str, precompile: bool, work: Path) -> None:
    env = {k: v for k, v in os.environ.items()
           if k not in ("NUMBA_CACHE_DIR", "PYTHONPATH", "VIRTUAL_ENV")}
    env["TOGGLEDYN_PRECOMPILE"] = "1" if precompile else "0"
    src = work / f"src-{label}"  # a clean copy: no build folder, no numba cache
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        ".git", "build", "dist", "__pycache__", "*.egg-info", ".*_cache", "*.sqlite*"))
    wheels = work / f"wheel-{label}"
    build, _ = _timed([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w",
                       str(wheels), str(src)], env, work)
    env_dir = work / f"venv-{label}"
    venv.create(env_dir, with_pip=True)
    py = env_dir / "bin" / "python"
    wheel = next(wheels.glob("toggledyn-*.whl"))
    install, _ = _timed([str(py), "-m", "pip", "install", "-q", str(wheel)], env, work)
    exe = str(env_dir / "bin" / "toggledyn")
    first, said = _timed([exe, *COMMAND], env, work)
    second, _ = _timed([exe, *COMMAND], env, work)
    note = " | ".join(line for line in said.splitlines() if line.strip()) or "(nothing)"
    print(f"{label:14s} wheel build {build:6.1f} s, install {install:5.1f} s, first "
          f"`toggledyn {' '.join(COMMAND)}` {first:6.1f} s, second {second:5.1f} s; "
          f"the first said: {note}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--keep", type=Path, default=None,
                    help="work in this folder and keep it (default: a temporary one)")
    args = ap.parse_args()
    if args.keep is not None:
        args.keep.mkdir(parents=True, exist_ok=True)
        work_cm = None
        work = args.keep
    else:
        work_cm = tempfile.TemporaryDirectory()
        work = Path(work_cm.name)
    try:
        _case("precompiled", True, work)
        _case("no-precompile", False, work)
    finally:
        if work_cm is not None:
            work_cm.cleanup()


if __name__ == "__main__":
    main()
