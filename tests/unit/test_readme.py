"""The README's promises: its Python example runs as written, and every `toggledyn`
command it lists that needs no file of the reader's own exits with status 0."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from toggledyn.cli import main

README = Path(__file__).resolve().parents[2] / "README.md"
TEXT = README.read_text(encoding="utf-8")


def test_python_example_runs() -> None:
    blocks = re.findall(r"```python\n(.*?)```", TEXT, flags=re.S)
    assert blocks, "the README has a Python example"
    for code in blocks:
        exec(compile(code, "README.md", "exec"), {})


def _commands() -> list[list[str]]:
    cmds = []
    for block in re.findall(r"```bash\n(.*?)```", TEXT, flags=re.S):
        for line in block.splitlines():
            line = line.split("#", 1)[0].strip()
            if "&&" in line:
                line = line.split("&&", 1)[1].strip()
            if line.startswith("toggledyn ") and not re.search(r"my_model|curve\.csv", line):
                cmds.append(shlex.split(line)[1:])
    return cmds


@pytest.mark.parametrize("argv", _commands(), ids=lambda a: " ".join(a)[:60])
def test_readme_command(argv: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                        capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)  # --plot / --csv files land in a scratch folder
    assert main(argv) == 0
    assert capsys.readouterr().out.strip()
