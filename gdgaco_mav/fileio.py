"""File output: the one place that writes a file by temporary file + rename, and the one place
that checks an output name.

Whatever a command writes (a mission, a report, a picture, the signing timestamp) either
appears whole or not at all: the content goes to a temporary file in the target's own
directory (so the rename cannot cross file systems), is flushed to disk, and replaces the
target with ``os.replace``. On any failure the temporary file is removed and the target is
left as it was.

A command with several outputs (``plan --out --report --plot``) writes them together or not
at all: inside ``with staged_outputs():`` every :func:`atomic_write` only fills its temporary
file; when the block ends normally all of them are renamed into place, and when it raises
(a failing report, a plot that cannot be drawn, "no safe route") none is. Should one of the
renames fail, the targets already replaced are restored.

:func:`check_output_path` is the check a command runs on each output name before any work
(extension, directory, writable, a name or path longer than the file system allows).
Sits below every layer, beside ``errors`` and ``config``.
"""

from __future__ import annotations

import contextlib
import contextvars
import os
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from gdgaco_mav.errors import GdgacoError

#: a temporary name keeps at most this much of the target's name (it must fit NAME_MAX too)
_TMP_NAME_KEEP = 64
#: fallbacks when the file system does not say (Linux: NAME_MAX 255 bytes, PATH_MAX 4096)
_NAME_MAX = 255
_PATH_MAX = 4096


@dataclass(slots=True)
class _Staged:
    target: Path
    tmp: str
    label: str
    error: type[GdgacoError]


@dataclass(slots=True)
class _Stage:
    files: list[_Staged] = field(default_factory=list)


_STAGE: contextvars.ContextVar[_Stage | None] = contextvars.ContextVar("gdgaco_mav_output_stage", default=None)


def _limit(directory: Path, name: str, fallback: int) -> int:
    try:
        return int(os.pathconf(directory, name))
    except (OSError, ValueError):
        return fallback


def check_output_path(path: str | os.PathLike[str], *, error: type[GdgacoError], what: str = "",
                      suffixes: tuple[str, ...] | None = None) -> Path:
    """Refuse an output name that cannot be written, before any work; returns it as a Path.

    Checks, each with one line naming ``what`` (the option) and the path: the extension (if
    ``suffixes`` is given), name and path length, that the directory exists and is writable and
    that the target is not a directory.
    """
    out = Path(path)
    label = f"{what} {_short(out)}" if what else _short(out)
    if not str(path).strip():
        raise error(f"{what or 'output'}: empty file name")
    if suffixes is not None and out.suffix.lower() not in suffixes:
        raise error(f"{label}: unknown extension {out.suffix[:20] or '(none)'!r} (expected {', '.join(suffixes)})")
    parent = out.parent if str(out.parent) else Path(".")
    name_max = _limit(parent, "PC_NAME_MAX", _NAME_MAX) if _exists_dir(parent) else _NAME_MAX
    too_long = [p for p in out.parts if len(os.fsencode(p)) > name_max]
    if too_long:
        raise error(f"{label}: file name too long ({len(os.fsencode(too_long[0]))} bytes, "
                    f"at most {name_max} allowed)")
    if len(os.fsencode(os.path.abspath(out))) >= _PATH_MAX:
        raise error(f"{label}: path too long (at most {_PATH_MAX - 1} bytes)")
    if not _exists_dir(parent):
        if os.path.lexists(parent):
            raise error(f"{label}: cannot write: {_short(parent)} is not a directory")
        raise error(f"{label}: directory {_short(parent)} does not exist")
    if _exists_dir(out):
        raise error(f"{label}: is a directory")
    if not os.access(parent, os.W_OK):
        raise error(f"{label}: directory {_short(parent)} is not writable")
    return out


def _exists_dir(p: Path) -> bool:
    try:
        return p.is_dir()
    except OSError:  # name too long, permission...: not a usable directory
        return False


def _short(p: Path | str, keep: int = 80) -> str:
    """A path for a message: long names shortened in the middle, so the error stays one line."""
    text = str(p)
    return text if len(text) <= keep else f"{text[:keep // 2]}...{text[-keep // 2:]}"


@contextlib.contextmanager
def staged_outputs() -> Iterator[None]:
    """Within the block every :func:`atomic_write` is staged; all are committed at its end."""
    if _STAGE.get() is not None:  # nested: the outer block commits
        yield
        return
    stage = _Stage()
    token = _STAGE.set(stage)
    try:
        yield
    except BaseException:
        _STAGE.reset(token)
        for f in stage.files:
            _remove(f.tmp)
        raise
    _STAGE.reset(token)
    _commit(stage.files)


def _commit(files: list[_Staged]) -> None:
    """Rename every staged file into place; if one rename fails, put back what was replaced."""
    done: list[tuple[_Staged, str | None]] = []
    try:
        for f in files:
            backup = None
            if f.target.exists():
                backup = f"{f.tmp}.old"
                try:
                    os.link(f.target, backup)
                except OSError:
                    backup = None
            try:
                os.replace(f.tmp, f.target)
            except OSError as exc:
                if backup:
                    _remove(backup)
                raise f.error(f"{f.label}: cannot write: {exc.strerror}") from None
            done.append((f, backup))
    except BaseException:
        for f, backup in reversed(done):
            if backup:
                with contextlib.suppress(OSError):
                    os.replace(backup, f.target)
            else:
                _remove(str(f.target))
        for f in files:
            _remove(f.tmp)
        raise
    for _, backup in done:
        if backup:
            _remove(backup)


def atomic_write(path: str | os.PathLike[str], write: Callable[[str], None], *,
                 error: type[GdgacoError], what: str = "") -> Path:
    """Produce ``path`` atomically: ``write(tmp_name)`` fills a temporary file, then it is renamed
    (inside :func:`staged_outputs`: when the block ends).

    Failures to create or fill the file raise ``error`` with one line naming ``what`` (e.g. the
    option ``--report``) and the path; any other exception from ``write`` propagates unchanged
    after the temporary file is removed. Returns the path written.
    """
    out = check_output_path(path, error=error, what=what)
    label = f"{what} {_short(out)}" if what else _short(out)
    directory = out.parent if str(out.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{out.name[:_TMP_NAME_KEEP]}.", suffix=".tmp", dir=directory)
    except OSError as exc:
        raise error(f"{label}: cannot write: {exc.strerror}") from None
    os.close(fd)
    try:
        write(tmp)
        with open(tmp, "rb+") as fh:  # make the content durable before it becomes visible
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        stage = _STAGE.get()
        if stage is not None:
            stage.files.append(_Staged(target=out, tmp=tmp, label=label, error=error))
        else:
            os.replace(tmp, out)
    except OSError as exc:
        _remove(tmp)
        raise error(f"{label}: cannot write: {exc.strerror or exc}") from None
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
        raise error(f"{_short(p)}: no such file") from None
    except IsADirectoryError:
        raise error(f"{_short(p)}: is a directory, expected a file") from None
    except UnicodeDecodeError:
        raise error(f"{_short(p)}: not a text file (invalid UTF-8)") from None
    except OSError as exc:
        raise error(f"{_short(p)}: cannot read: {exc.strerror}") from None
