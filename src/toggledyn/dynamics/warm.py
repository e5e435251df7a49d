"""The kernel's first compile on two cores.

numba compiles each kernel function at its first call into its on-disk cache, on one
core (it holds the GIL).  ``pip install .`` builds that cache into the package
(:mod:`toggledyn.precompile`); where it is missing or was built for another processor
(an editable install, a wheel from elsewhere, a changed kernel) nothing is cached, and
the integrator ``simulate`` alone is about two thirds of the first compile.  :func:`start` — called
where the tables find the kernel uncompiled — launches a second Python process that
compiles ``simulate`` into the cache on a small bundled model while this process goes
on (its tables, the start's settle, the recorder: :func:`wait` compiles the recorder
first); :func:`wait`, before this process's first call of ``simulate``, lets it load
the machine code from the cache instead of compiling it again.

Nothing depends on the second process for its result: if it cannot start, fails or is
slower than ``timeout``, this process compiles ``simulate`` itself (the same machine
code), and what ran is the same engine either way.  It is not used in a process that
is itself a worker (a study's), nor with fewer than two cores, nor when
``TOGGLEDYN_PARALLEL_COMPILE=0``.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import subprocess
import sys
from collections.abc import Callable

_log = logging.getLogger("toggledyn")

#: the environment variable that marks the compiling process (it starts no other)
CHILD = "TOGGLEDYN_WARM_CHILD"

_proc: subprocess.Popen[bytes] | None = None


def start() -> bool:
    """Launch the process that compiles ``simulate`` into numba's cache, unless one
    runs, this is that process or a worker, the machine has one core or the
    environment says ``TOGGLEDYN_PARALLEL_COMPILE=0``.  Returns whether one runs."""
    global _proc
    if _proc is not None:
        return _proc.poll() is None
    if (os.environ.get(CHILD) or os.environ.get("TOGGLEDYN_PARALLEL_COMPILE", "1") == "0"
            or (os.cpu_count() or 1) < 2 or multiprocessing.parent_process() is not None
            or not _cache_writable()):
        return False
    env = dict(os.environ, **{CHILD: "1"})
    try:
        _proc = subprocess.Popen([sys.executable, "-m", "toggledyn.dynamics.warm"], env=env,
                                 stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL)
    except OSError as exc:  # no second process: this one compiles everything
        _log.debug("kernel compile in a second process not started: %s", exc)
        return False
    return True


def _cache_writable() -> bool:
    """Whether numba can write the kernel's cache (else the second process's work would
    be lost and this process would compile after waiting for it)."""
    from toggledyn.dynamics import _kernel as kern

    path = getattr(getattr(kern.simulate, "_cache", None), "cache_path", None)
    if not path:
        return False
    try:
        os.makedirs(path, exist_ok=True)
    except OSError:
        return False
    return os.access(path, os.W_OK)


def wait(before: Callable[[], None] | None = None, timeout: float = 900.0) -> None:
    """If the compiling process runs: call ``before`` (work this process compiles
    meanwhile), then wait for it (at most ``timeout`` s; then it is stopped and this
    process compiles ``simulate`` itself)."""
    global _proc
    if _proc is None or _proc.returncode is not None:
        return
    if before is not None and _proc.poll() is None:
        before()
    try:
        _proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        _proc.kill()
        _proc.wait()


def _compile() -> None:
    """What the second process does: one short run of a bundled model on the kernel
    (its types are every model's), which compiles ``simulate`` into the cache."""
    from toggledyn.dynamics.tabulated import TabulatedOperation
    from toggledyn.examples import example_path
    from toggledyn.model.loader import load_model

    mech = load_model(example_path("fourbar-toggle"))
    tab = TabulatedOperation(mech, mech.operations[0].name, friction="coupled", nodes=41)
    p = tab.params(mech)[0]._replace(tf=1e-5)
    tab.run(p, record=8)


if __name__ == "__main__":
    _compile()
