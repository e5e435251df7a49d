"""Evaluating designs: in-process, on all local cores, or on a Dask cluster.

A *design* is a mapping of variable → SI value: model paths
(``springs.drive.stiffness``, see :mod:`toggledyn.design.variables`) and the
pseudo-variables of :data:`PSEUDO_VARIABLES` (scale factors on the closing springs and
on friction).  An *evaluator* turns a design into its responses; the default,
:class:`ModelEvaluator`, carries the model's TOML text, the operation, the response
names and the simulation options, so it pickles small and runs on any worker (each
worker process parses the model once and caches it).

:class:`Runner` sends designs in chunks to

* the calling process (``workers=1``, and any single design),
* a :class:`concurrent.futures.ProcessPoolExecutor` of ``workers`` processes
  (default: every core this process may use), or
* a Dask cluster, given a scheduler address (``"tcp://host:8786"``) or a
  :class:`distributed.Client`,

and yields the outcomes as chunks finish.  A :class:`~toggledyn.errors.ToggledynError`
raised by one design is its outcome (``status = "failed"`` with the message), not the
end of the study.
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import os
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from toggledyn.errors import ModelError, ToggledynError
from toggledyn.model.elements import Mechanism

#: pseudo-variables a design may set besides model paths (dimensionless factors)
PSEUDO_VARIABLES: dict[str, str] = {
    "@closing_energy": "factor on the closing springs, applied as the study's closing "
                       "mode (preload, stiffness or force; see scale_closing_energy)",
    "@relaxation": "spring relaxation over life: factor on the closing springs applied as "
                   "the relaxation mode (default: preload)",
    "@friction": "friction growth over life: factor on every joint's mu and mu_static",
}

class StudyRunError(ToggledynError, RuntimeError):
    """The execution of a study failed as a whole (a worker process died)."""


#: An evaluator: design (variable → SI value) → responses (name → float)
Evaluator = Callable[[Mapping[str, float]], Mapping[str, float]]

_MODELS: dict[str, Mechanism] = {}
_COUPLED: dict[tuple[str, str | None], bool] = {}
#: sha256 hex digests of recent model texts, by the text (a str caches its own hash)
_DIGESTS: dict[str, str] = {}


def _digest(text: str) -> str:
    """The sha256 hex digest of ``text`` (memoized: a study asks it of every design)."""
    hit = _DIGESTS.get(text)
    if hit is None:
        if len(_DIGESTS) >= 8:
            _DIGESTS.clear()
        hit = _DIGESTS[text] = hashlib.sha256(text.encode()).hexdigest()
    return hit


def cached_model(text: str, name: str) -> Mechanism:
    """The mechanism of the model file text ``text`` (parsed once per process)."""
    key = _digest(text) + "/" + name
    mech = _MODELS.get(key)
    if mech is None:
        import tomllib

        from toggledyn.model.loader import model_from_dict

        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ModelError(f"model {name}: not valid TOML: {exc}") from None
        mech = model_from_dict(data, default_name=name)
        if len(_MODELS) >= 8:
            _MODELS.clear()
        _MODELS[key] = mech
    return mech


def apply_design(mech: Mechanism, design: Mapping[str, float], *,
                 closing_mode: str = "preload", relaxation_mode: str = "preload",
                 closing_springs: Sequence[str] | None = None) -> Mechanism:
    """The variant of ``mech`` for ``design``.

    Model paths are set first (:func:`~toggledyn.design.variables.variant`), then the
    pseudo-variables scale the result: ``@friction`` every joint's friction
    coefficients, ``@relaxation`` the closing springs in ``relaxation_mode``, and
    ``@closing_energy`` the closing springs in ``closing_mode``.
    """
    from toggledyn.design.responses import scale_closing_energy, scale_friction
    from toggledyn.design.variables import variant

    paths = {k: float(v) for k, v in design.items() if not k.startswith("@")}
    unknown = [k for k in design if k.startswith("@") and k not in PSEUDO_VARIABLES]
    if unknown:
        raise ModelError(f"unknown pseudo-variable(s) {', '.join(unknown)}; known: "
                         f"{', '.join(PSEUDO_VARIABLES)}", "design")
    from toggledyn.model.elements import _DEFER_CHECK

    springs = None if closing_springs is None else list(closing_springs)
    token = _DEFER_CHECK.set(True)  # validate the finished variant once, not each step
    try:
        out = variant(mech, paths) if paths else mech
        if "@friction" in design:
            out = scale_friction(out, float(design["@friction"]))
        if "@relaxation" in design:
            out = scale_closing_energy(out, float(design["@relaxation"]), relaxation_mode,
                                       springs)
        if "@closing_energy" in design:
            out = scale_closing_energy(out, float(design["@closing_energy"]), closing_mode,
                                       springs)
    finally:
        _DEFER_CHECK.reset(token)
    if out is mech:
        return out
    from toggledyn.model.validation import CHECKED_BASE, TRUSTED_REFERENCES, check_mechanism

    # the finished variant is checked once: its point references are mech's (a design
    # sets values only), and the elements it shares with mech (checked when mech was
    # made) are not checked again; every changed element is
    trust = TRUSTED_REFERENCES.set(True)
    checked = CHECKED_BASE.set(mech)
    try:
        check_mechanism(out)
    finally:
        CHECKED_BASE.reset(checked)
        TRUSTED_REFERENCES.reset(trust)
    return out


@dataclass(frozen=True)
class ModelEvaluator:
    """The default evaluator: simulate the model variant of a design.

    ``model_text``: the model file's TOML text; ``model_name``: its name (file stem);
    ``operation``: the operation (None = the first); ``responses``: names for
    :func:`~toggledyn.design.responses.compute_responses`; ``options``: simulation
    options (pairs); ``fixed``: overrides applied to every design before its own;
    ``closing_mode`` / ``relaxation_mode`` / ``closing_springs``: how the
    pseudo-variables scale the closing springs.
    """

    model_text: str
    model_name: str
    operation: str | None
    responses: tuple[str, ...]
    options: tuple[tuple[str, Any], ...] = ()
    fixed: tuple[tuple[str, float], ...] = ()
    closing_mode: str = "preload"
    relaxation_mode: str = "preload"
    closing_springs: tuple[str, ...] | None = None

    def mechanism(self, design: Mapping[str, float]) -> Mechanism:
        """The model variant of ``design`` (fixed overrides, then the design's)."""
        full = dict(self.fixed)
        full.update(design)
        return apply_design(cached_model(self.model_text, self.model_name), full,
                            closing_mode=self.closing_mode,
                            relaxation_mode=self.relaxation_mode,
                            closing_springs=self.closing_springs)

    def _coupled(self) -> bool:
        """Whether the model's operation needs the coupled engine (contacts or several
        assemblies): there ``engine = "auto"`` takes the tabulated engine, elsewhere the
        single-assembly engine, which is fast already."""
        key = (_digest(self.model_text), self.operation)
        hit = _COUPLED.get(key)
        if hit is None:
            from toggledyn.dynamics.coupled import needs_coupled

            mech = cached_model(self.model_text, self.model_name)
            op = mech.operation(self.operation) if self.operation else mech.operations[0]
            hit = _COUPLED[key] = needs_coupled(mech, op)
        return hit

    def prepare(self) -> None:
        """Build the tabulated engine's tables and load (or compile) its kernel now,
        when this study will use it: called by :class:`Runner` before it starts worker
        processes, which then inherit both instead of each building them."""
        opts = dict(self.options)
        engine = opts.pop("engine", "auto")
        if engine == "coupled" or (engine == "auto" and not self._coupled()):
            return
        from toggledyn.design.fast import tabulated_responses

        base = cached_model(self.model_text, self.model_name)
        with contextlib.suppress(ToggledynError):
            tabulated_responses(base, self.operation, self.responses,
                                {**opts, "t_end": 1e-4}, text=self.model_text, base=base)

    def __call__(self, design: Mapping[str, float]) -> dict[str, float]:
        return self.evaluate_with_engine(design)[0]

    def evaluate_with_engine(self, design: Mapping[str, float]
                             ) -> tuple[dict[str, float], str]:
        """The responses of ``design`` and the engine that computed them (the labels of
        :mod:`toggledyn.design.fast`: ``"tabulated"``, ``"tabulated:geometry"``,
        ``"tabulated:wide"``, ``"tabulated:periodic"``,
        ``"exact"``, ``"exact:fallback(reason)"``)."""
        from toggledyn.design.responses import compute_responses

        opts = dict(self.options)
        if self.closing_springs is not None:
            opts["closing_springs"] = list(self.closing_springs)
        engine = opts.pop("engine", "auto")
        mech = self.mechanism(design)
        label = "exact"
        if engine == "tabulated" or (engine == "auto" and self._coupled()):
            from toggledyn.design.fast import tabulated_run

            out, why = tabulated_run(mech, self.operation, self.responses, opts,
                                     text=self.model_text,
                                     base=cached_model(self.model_text, self.model_name))
            if out is not None:
                return out, why
            if engine == "tabulated":
                raise ModelError(f"the tabulated engine cannot evaluate this design ({why}); "
                                 "set engine = 'auto' or 'coupled' in [simulation]", "study")
            label = f"exact:fallback({why})"
        return compute_responses(mech, self.operation, self.responses,
                                 {**opts, "engine": engine}), label


@dataclass(frozen=True)
class Outcome:
    """What became of one design: ``status`` ``"ok"`` with its ``responses`` or
    ``"failed"`` with the ``error`` message; ``elapsed_s`` its evaluation time (s);
    ``engine`` the engine that computed it, when the evaluator says (see
    :meth:`ModelEvaluator.evaluate_with_engine`)."""

    key: str
    responses: dict[str, float]
    status: str
    error: str | None
    elapsed_s: float
    engine: str = ""


def evaluate_one(evaluator: Evaluator, key: str, design: Mapping[str, float]) -> Outcome:
    """Evaluate one design; a :class:`ToggledynError` becomes a failed outcome."""
    t0 = time.perf_counter()
    engine = ""
    try:
        with_engine = getattr(evaluator, "evaluate_with_engine", None)
        if with_engine is not None:
            raw, engine = with_engine(design)
        else:
            raw = evaluator(design)
        resp = {str(k): float(v) for k, v in raw.items()}
    except ToggledynError as exc:
        return Outcome(key, {}, "failed", f"{type(exc).__name__}: {exc}",
                       time.perf_counter() - t0, engine)
    return Outcome(key, resp, "ok", None, time.perf_counter() - t0, engine)


def evaluate_chunk(evaluator: Evaluator,
                   chunk: Sequence[tuple[str, Mapping[str, float]]]) -> list[Outcome]:
    """Evaluate designs one after the other (the unit of work sent to a worker)."""
    return [evaluate_one(evaluator, key, design) for key, design in chunk]


def _worker_init() -> None:  # pragma: no cover - runs in worker processes
    """Set up a worker process: Ctrl-C is the parent's to handle, SIGTERM ends the
    worker at once (not a handler inherited from the parent), and on Linux the worker
    is sent SIGTERM when its parent dies (no orphans after a kill -9 of the study)."""
    import signal
    import sys

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if sys.platform == "linux":
        with contextlib.suppress(OSError, AttributeError):
            import ctypes

            pr_set_pdeathsig = 1
            ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, int(signal.SIGTERM))


def local_cores() -> int:
    """Cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


class Runner:
    """Evaluates designs with one evaluator, locally or on Dask.

    ``workers``: local processes (default every usable core; 1 = in the calling
    process); ``scheduler``: a Dask scheduler address or ``distributed.Client`` (takes
    precedence over ``workers``); ``chunk_size``: designs per task (default: enough
    tasks for 4 per worker, at most 8 designs each).  Use as a context manager.
    """

    def __init__(self, evaluator: Evaluator, *, workers: int | None = None,
                 scheduler: Any = None, chunk_size: int | None = None) -> None:
        if workers is not None and int(workers) < 1:
            raise ModelError(f"workers must be >= 1, got {workers!r}", "study")
        self.evaluator = evaluator
        self.workers = local_cores() if workers is None else int(workers)
        self.chunk_size = chunk_size
        self._scheduler = scheduler
        self._client: Any = None
        self._own_client = False
        self._pool: Any = None
        self._ev_future: Any = None
        prepare = getattr(evaluator, "prepare", None)
        if prepare is not None and scheduler is None:
            prepare()  # before the workers fork: they inherit what it built
        if scheduler is not None:
            self._connect(scheduler)
        elif self.workers > 1:
            self._start_pool()

    # -------------------------------------------------------------- set-up
    def _start_pool(self) -> None:
        """Start the worker processes now, while this process has no other threads (a
        progress bar starts one): on Linux they are forked then, cheaply and without
        re-importing the main script; elsewhere, or when threads already run, the
        forkserver (or spawn) start method is used, which needs the usual
        ``if __name__ == "__main__":`` guard in scripts."""
        import concurrent.futures as cf
        import multiprocessing as mp
        import sys
        import threading

        if self._pool is not None:
            return
        methods = mp.get_all_start_methods()
        if sys.platform == "linux" and "fork" in methods and threading.active_count() == 1:
            ctx = mp.get_context("fork")
        elif "forkserver" in methods:
            ctx = mp.get_context("forkserver")
            ctx.set_forkserver_preload(["toggledyn.design.execute",
                                        "toggledyn.design.responses"])
        else:  # pragma: no cover - Windows
            ctx = mp.get_context("spawn")
        self._pool = cf.ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx,
                                            initializer=_worker_init)
        self._pool.submit(int).result()  # launch the workers before any thread starts

    def _connect(self, scheduler: Any) -> None:
        from toggledyn.extras import require_extra

        require_extra("cluster", "running on a Dask cluster (--scheduler)")
        from distributed import Client

        if isinstance(scheduler, Client):
            self._client = scheduler
        else:
            try:
                self._client = Client(str(scheduler), timeout="20s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise ModelError(f"cannot reach the Dask scheduler {scheduler!r}: {exc}",
                                 "study") from None
            self._own_client = True
        n = sum(w.get("nthreads", 1)
                for w in self._client.scheduler_info().get("workers", {}).values())
        self.workers = max(1, n)

    @property
    def description(self) -> str:
        if self._client is not None:
            return f"dask {self._client.scheduler.address} ({self.workers} threads)"
        return "in-process" if self.workers == 1 else f"{self.workers} local processes"

    @property
    def parallelism(self) -> int:
        """How many designs can run at once."""
        return self.workers

    def __enter__(self) -> Runner:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        self.close(abort=exc_type is not None)

    def close(self, abort: bool = False) -> None:
        """Shut the pool down and close a client this runner opened; ``abort`` (after
        an interruption) stops the worker processes without waiting for their work."""
        if self._pool is not None:
            procs = list((getattr(self._pool, "_processes", None) or {}).values())
            if abort:
                for p in procs:
                    p.terminate()
            self._pool.shutdown(wait=not abort, cancel_futures=True)
            self._pool = None
            if abort:  # no worker outlives the study: wait briefly, then kill
                for p in procs:
                    p.join(timeout=2.0)
                    if p.is_alive():
                        p.kill()
                        p.join(timeout=1.0)
        if self._client is not None and self._own_client:
            self._client.close()
        self._client = None

    def _chunks(self, items: Sequence[tuple[str, Mapping[str, float]]]
                ) -> list[list[tuple[str, dict[str, float]]]]:
        size = self.chunk_size or max(1, min(8, math.ceil(len(items) / (4 * self.parallelism))))
        flat = [(k, dict(d)) for k, d in items]
        return [flat[i:i + size] for i in range(0, len(flat), size)]

    # -------------------------------------------------------------- running
    def map(self, items: Sequence[tuple[str, Mapping[str, float]]]) -> Iterator[list[Outcome]]:
        """Evaluate ``(key, design)`` pairs; yields lists of outcomes as chunks finish
        (in completion order)."""
        if not items:
            return
        if self._client is not None:
            yield from self._map_dask(items)
        elif self.workers == 1 or len(items) == 1:
            for key, design in items:
                yield [evaluate_one(self.evaluator, key, design)]
        else:
            yield from self._map_pool(items)

    def _map_pool(self, items: Sequence[tuple[str, Mapping[str, float]]]
                  ) -> Iterator[list[Outcome]]:
        import concurrent.futures as cf
        from concurrent.futures.process import BrokenProcessPool

        self._start_pool()
        futs = [self._pool.submit(evaluate_chunk, self.evaluator, c)
                for c in self._chunks(items)]
        try:
            for f in cf.as_completed(futs):
                try:
                    yield f.result()
                except BrokenProcessPool as exc:
                    raise StudyRunError(
                        f"a worker process died ({exc}); the designs that finished are in "
                        "the study file: rerun to resume (perhaps with fewer --workers)"
                    ) from None
        finally:
            for f in futs:
                f.cancel()

    def _map_dask(self, items: Sequence[tuple[str, Mapping[str, float]]]
                  ) -> Iterator[list[Outcome]]:
        from distributed import as_completed

        client = self._client
        if self._ev_future is None:
            self._ev_future = client.scatter(self.evaluator, broadcast=True, hash=False)
        chunks = self._chunks(items)
        futs = client.map(evaluate_chunk, [self._ev_future] * len(chunks), chunks, pure=False)
        try:
            for f in as_completed(futs):
                yield f.result()
        finally:
            client.cancel([f for f in futs if not f.done()])
