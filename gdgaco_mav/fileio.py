"""Atomic file output: the one place that writes a file by temporary file + rename.

Whatever a command writes (a mission, a report, a picture, the signing timestamp) either
appears whole or not at all: the content goes to a temporary file in the target's own
directory (so the rename cannot cross file systems), is flushed to disk, and replaces the
target with ``os.replace``. On any failure the temporary file is removed and the target is
left as it was. Sits below every layer, beside ``errors`` and ``config``.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path

from gdgaco_mav.errors import GdgacoError


def atomic_write(path: str | os.PathLike[str], write: Callable[[str], None], *,
                 error: type[GdgacoError], what: str = "") -> Path:
    """Produce ``path`` atomically: ``write(tmp_name)`` fills a temporary file, then it is renamed.

    Failures to create or fill the file raise ``error`` with one line naming ``what`` (e.g. the
    option ``--report``) and the path; any other exception from ``write`` propagates unchanged
    after the temporary file is removed. Returns the path written.
    """
    out = Path(path)
    label = f"{what} {out}" if what else str(out)
    if out.is_dir():
        raise error(f"{label}: is a directory")
    directory = out.parent if str(out.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=directory)
    except OSError as exc:
        why = exc.strerror if directory.is_dir() else f"directory {directory} does not exist"
        raise error(f"{label}: cannot write: {why}") from None
    os.close(fd)
    try:
        write(tmp)
        with open(tmp, "rb+") as fh:  # make the content durable before it becomes visible
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, out)
    except OSError as exc:
        _remove(tmp)
        raise error(f"{label}: cannot write: {exc.strerror}") from None
    except BaseException:
        _remove(tmp)
        raise
    return out


def atomic_write_text(path: str | os.PathLike[str], text: str, *, error: type[GdgacoError],
                      what: str = "") -> Path:
    """Write ``text`` (UTF-8, ``\\n`` line ends) to ``path`` atomically; see :func:`atomic_write`."""

    def write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)

    return atomic_write(path, write, error=error, what=what)


def _remove(tmp: str) -> None:
    try:
        os.unlink(tmp)
    except OSError:
        pass


def read_text(path: str | os.PathLike[str], *, error: type[GdgacoError]) -> str:
    """The UTF-8 text of ``path``; a missing, unreadable or binary file raises ``error`` in one line."""
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{p}: no such file") from None
    except IsADirectoryError:
        raise error(f"{p}: is a directory, expected a file") from None
    except UnicodeDecodeError:
        raise error(f"{p}: not a text file (invalid UTF-8)") from None
    except OSError as exc:
        raise error(f"{p}: cannot read: {exc.strerror}") from None
