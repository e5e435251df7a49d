"""Bundled example models and studies (package data)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from toggledyn.errors import ModelError


def _dir() -> Path:
    return Path(str(resources.files("toggledyn.examples")))


def example_names() -> list[str]:
    """Names of the bundled example models (file stems)."""
    return sorted(p.stem for p in _dir().glob("*.toml"))


def example_path(name: str) -> Path:
    """Path of the bundled example ``name``."""
    p = _dir() / f"{name}.toml"
    if not p.is_file():
        raise ModelError(f"no bundled example {name!r}; examples are: {', '.join(example_names())}")
    return p


def bundled_curve(name: str) -> Path | None:
    """The bundled measured curve ``name`` (``examples/curves/NAME``), or None."""
    p = _dir() / "curves" / name
    return p if name and "/" not in name and p.is_file() else None


def resolve_model(source: str | Path) -> Path:
    """A model path: ``source`` itself if it is a file, else the bundled example named so."""
    p = Path(source)
    if p.is_file():
        return p
    if p.suffix == "" and str(source) in example_names():
        return example_path(str(source))
    raise ModelError(
        f"{str(source)!r} is neither a model file nor a bundled example; examples are: "
        f"{', '.join(example_names())} (run 'toggledyn examples')")


def example_description(name: str) -> str:
    """The ``description`` line of a bundled example (read without full validation)."""
    import tomllib

    data = tomllib.loads(example_path(name).read_text(encoding="utf-8"))
    return str(data.get("description", ""))
