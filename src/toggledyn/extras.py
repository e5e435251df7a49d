"""Optional dependencies: which extra installs what, and one clear line when missing."""

from __future__ import annotations

import importlib.util

from toggledyn.errors import MissingExtraError

#: extra → the module it installs
EXTRAS: dict[str, str] = {"plot": "matplotlib", "data": "pandas", "cluster": "distributed",
                          "validate": "exudyn"}


def require_extra(extra: str, purpose: str) -> None:
    """Raise :class:`~toggledyn.errors.MissingExtraError` (one line naming the extra to
    install) when the optional dependency of ``extra`` is not installed; ``purpose``
    says what needs it (``"--plot"``, ``"to_dataframe()"``)."""
    module = EXTRAS[extra]
    if importlib.util.find_spec(module) is None:
        raise MissingExtraError(
            f"{purpose} needs {module}, which is not installed: "
            f'pip install "toggledyn[{extra}]"')
