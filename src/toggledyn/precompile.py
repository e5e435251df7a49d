"""Build the kernel's machine code ahead of the first command.

numba compiles the simulation kernel (:mod:`toggledyn.dynamics._kernel`, with the
compiled helpers of :mod:`toggledyn.dynamics.tabulated` and
:mod:`toggledyn.kinematics.batch`) at its first call and keeps the machine code in its
on-disk cache, in the ``__pycache__`` folders next to those modules: about 55 s of CPU
once per install.  ``python -m toggledyn.precompile`` pays that cost now: it
runs the bundled models through every kernel entry the commands call (a single-assembly
run with and without friction, the breaker's closing with its dynamic margin and its
opening, each recorded), so that every signature they use is compiled and cached.

The package's build (``setup.py``) runs it on the built package, so that a wheel built
on a machine carries the machine code for that machine's processor and the first
command after ``pip install .`` loads it instead of compiling.  numba keys each cached
entry by the source file's contents (SHA-256), its own version and the processor (name
and features): on another processor, another numba version or a changed source, numba
ignores the entry and compiles, and the first command says so
(:func:`toggledyn.dynamics._kernel.needs_compile`).  ``toggledyn compile`` runs the same
(after an editable install, for instance).
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
import time

#: the commands whose kernel calls are compiled: every entry and argument type the
#: commands, studies and the validation use
COMMANDS: tuple[tuple[str, ...], ...] = (
    ("run", "fourbar-toggle"),
    ("run", "toggle-clamp"),
    ("close", "vacuum-breaker"),
    ("open", "vacuum-breaker"),
)


def precompile(*, quiet: bool = False) -> float:
    """Run :data:`COMMANDS` (their output discarded), compiling whatever the cache
    lacks; returns the wall time (s).  Raises whatever a command raises."""
    from toggledyn.cli import main

    t0 = time.perf_counter()
    for argv in COMMANDS:
        if not quiet:
            print(f"toggledyn: compiling the kernel for `toggledyn {' '.join(argv)}` ...",
                  file=sys.stderr, flush=True)
        with contextlib.redirect_stdout(io.StringIO()):
            code = main(list(argv))
        if code not in (None, 0):
            raise RuntimeError(f"`toggledyn {' '.join(argv)}` exited with {code}")
    return time.perf_counter() - t0


def _main() -> int:
    if os.environ.get("NUMBA_DISABLE_JIT") == "1":
        print("toggledyn: NUMBA_DISABLE_JIT=1, nothing to compile", file=sys.stderr)
        return 0
    wall = precompile()
    print(f"toggledyn: the kernel's machine code is in numba's cache ({wall:.0f} s)",
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(_main())
