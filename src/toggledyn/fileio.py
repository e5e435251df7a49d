"""Writing result files so that an interrupted run never leaves a half-written file.

Files are written to a temporary name beside the target and renamed over it only when
complete (``os.replace`` is atomic on one file system): an earlier file of the same
name survives an interruption intact.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable
from pathlib import Path


def atomic_write(path: str | os.PathLike[str], write: Callable[[str], None]) -> None:
    """Call ``write(tmp_path)`` and move the finished file to ``path``.

    The temporary file is removed on any failure or interruption (KeyboardInterrupt, the
    CLI's SIGTERM); a failure of the file system (disk full, no permission) raises
    :class:`~toggledyn.errors.OutputError` naming ``path``, with an earlier file of that
    name left as it was.
    """
    target = Path(path)
    tmp: str | None = None
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=target.suffix or ".tmp",
                                   dir=target.parent)
        os.close(fd)
        write(tmp)
        os.chmod(tmp, 0o666 & ~_umask())  # the permissions a plain open() would give
        os.replace(tmp, target)
    except OSError as exc:
        _remove(tmp)
        from toggledyn.errors import OutputError

        raise OutputError(f"cannot write {str(target)!r}: {exc.strerror or exc}; nothing "
                          "was replaced (an earlier file of that name is kept)") from exc
    except BaseException:
        _remove(tmp)
        raise


def _remove(tmp: str | None) -> None:
    if tmp is not None:
        with contextlib.suppress(OSError):
            os.unlink(tmp)


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask
