"""Whether the first kernel call compiles: the cache must hold this processor's code."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest

from toggledyn.dynamics import _kernel as kern


def _fake_simulate(index: Path, entries: dict) -> SimpleNamespace:
    """A stand-in for the uncompiled integrator whose numba cache index is ``index``
    holding ``entries`` (the real dispatcher's compile context)."""
    cfile = SimpleNamespace(_index_path=str(index), _load_index=lambda: dict(entries))
    return SimpleNamespace(signatures=[], _cache=SimpleNamespace(_cache_file=cfile),
                           targetctx=kern.simulate.targetctx)


def test_a_cache_for_another_processor_does_not_count(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    here = kern.simulate.targetctx.codegen().magic_tuple()
    other = (here[0], "some-other-cpu", "+sse2")
    index = tmp_path / "_kernel.simulate-1.py311.nbi"
    monkeypatch.setattr(kern, "simulate", _fake_simulate(index, {("sig", here, "h"): "1"}))
    assert kern.needs_compile()  # no index file: nothing cached
    index.write_bytes(b"")
    assert not kern.needs_compile()  # this processor's entry
    monkeypatch.setattr(kern, "simulate", _fake_simulate(index, {("sig", other, "h"): "1"}))
    assert kern.needs_compile()  # built elsewhere: numba compiles, the command says so
    monkeypatch.setattr(kern, "simulate", _fake_simulate(index, {}))
    assert kern.needs_compile()  # a stale index (another source or numba version)


def test_the_compile_command_leaves_the_kernel_cached(capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    from toggledyn.cli import main

    assert main(["compile"]) == 0
    out = capsys.readouterr().out
    assert "numba's cache" in out
    assert not kern.needs_compile()
    # this processor's integrator is in the on-disk index (what a later process loads)
    cfile = kern.simulate._cache._cache_file
    magic = kern.simulate.targetctx.codegen().magic_tuple()
    assert any(key[1] == magic for key in cfile._load_index())
