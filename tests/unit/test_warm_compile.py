"""The kernel's first compile on two cores (toggledyn.dynamics.warm): the second
process is optional and declared off by the environment; nothing waits on a process
that does not run; the second process's program compiles (or loads) the integrator."""

from __future__ import annotations

import pytest

from toggledyn.dynamics import _kernel as kern
from toggledyn.dynamics import warm


@pytest.mark.parametrize("env", [{"TOGGLEDYN_PARALLEL_COMPILE": "0"}, {warm.CHILD: "1"}])
def test_no_second_process_where_the_environment_says_so(monkeypatch: pytest.MonkeyPatch,
                                                        env: dict[str, str]) -> None:
    monkeypatch.setattr(warm, "_proc", None)
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    assert warm.start() is False
    assert warm._proc is None


def test_no_second_process_when_the_cache_cannot_be_written(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(warm, "_proc", None)
    monkeypatch.delenv(warm.CHILD, raising=False)
    monkeypatch.setenv("TOGGLEDYN_PARALLEL_COMPILE", "1")
    monkeypatch.setattr(warm.os, "access", lambda path, mode: False)
    assert warm._cache_writable() is False
    assert warm.start() is False
    assert warm._proc is None


def test_waiting_with_nothing_running_returns_at_once(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(warm, "_proc", None)
    called: list[int] = []
    warm.wait(before=lambda: called.append(1))
    assert called == []


def test_the_second_process_program_leaves_the_integrator_compiled() -> None:
    warm._compile()  # in this process: compiles, or loads what an earlier run cached
    assert kern.simulate.signatures
    # what the parent process then loads: numba's on-disk index holds this processor's
    # machine code of the integrator (a kernel numba cannot cache would fail here)
    cfile = kern.simulate._cache._cache_file
    magic = kern.simulate.targetctx.codegen().magic_tuple()
    assert any(key[1] == magic for key in cfile._load_index())
