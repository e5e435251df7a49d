"""Build hook: compile the simulation kernel into the built package.

Everything about the package is declared in ``pyproject.toml``; this file only adds one
step to ``build_py``: once the modules are copied into the build folder, run
``python -m toggledyn.precompile`` on them, so that numba's cache of the
kernel's machine code (``__pycache__/*.nbi``, ``*.nbc`` next to the kernel's modules)
goes into the wheel and the first command after ``pip install .`` does not compile
(see :mod:`toggledyn.precompile`).  About a minute of the build.

Skipped for an editable install (the kernel compiles at its first call there, or with
``toggledyn compile``) and when ``TOGGLEDYN_PRECOMPILE=0``.  When it cannot run (a build
environment without the runtime dependencies, a failure) the build goes on without the
cache and says so: the first command then compiles, as it says.
"""

from __future__ import annotations

import os
import subprocess
import sys

from setuptools import setup
from setuptools.command.build_py import build_py


class BuildWithKernel(build_py):
    """``build_py``, then the kernel compiled into the build folder's numba cache."""

    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False) or os.environ.get(
                "TOGGLEDYN_PRECOMPILE", "1") == "0":
            return
        lib = os.path.abspath(self.build_lib)
        env = {k: v for k, v in os.environ.items()
               if k not in ("NUMBA_CACHE_DIR", "NUMBA_DISABLE_JIT")}
        env["PYTHONPATH"] = lib + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH")
                                   else "")
        print("toggledyn: compiling the simulation kernel into the package (about a minute;"
              " TOGGLEDYN_PRECOMPILE=0 skips it)", file=sys.stderr, flush=True)
        try:
            done = subprocess.run([sys.executable, "-m", "toggledyn.precompile"],
                                  env=env, cwd=lib, check=False).returncode == 0
        except OSError as exc:
            print(f"toggledyn: kernel not precompiled ({exc})", file=sys.stderr)
            return
        if not done:
            print("toggledyn: kernel not precompiled (see above); the first command "
                  "compiles it", file=sys.stderr)


setup(cmdclass={"build_py": BuildWithKernel})
