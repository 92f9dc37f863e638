"""Writing output files whole or not at all.

Every file varplan_pin writes (results, trajectories, HTML pages, figures,
summaries) goes through :func:`atomic_output`: the content is written to a
temporary file in the destination's folder and renamed over the destination
(``os.replace``) only once it is complete. A full disk, a quota or a killed
process therefore leaves the previous file (or none), never half of one. A
failure is an :class:`OutputError` naming the file.

A destination that exists and is not a regular file (``/dev/null``, a FIFO,
``/dev/stdout``) cannot be replaced by a rename: it is written directly.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import stat
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from varplan_pin.core.errors import OutputError


def _destination(path: str | Path) -> Path:
    """``path`` with its symbolic links followed (the file a write should change)."""
    return Path(os.path.realpath(os.fspath(path)))


def _is_special(path: Path) -> bool:
    """Whether ``path`` exists and is not a regular file or a folder (a device, a FIFO)."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return False
    return not stat.S_ISREG(mode) and not stat.S_ISDIR(mode)


def _failure(path: str | Path, exc: OSError, what: str, existed: bool | None) -> OutputError:
    """The error of a failed write; ``existed`` None for a device or pipe written in place."""
    why = exc.strerror or type(exc).__name__
    after = {None: "", True: "; the existing file is unchanged", False: "; no file was written"}
    return OutputError(f"cannot write {what} ({why}){after[existed]}", source=str(path))


@contextlib.contextmanager
def atomic_output(
    path: str | Path, mode: str = "w", what: str = "the file", **open_args
) -> Iterator[IO]:
    """A file object whose content replaces ``path`` when the block ends without error.

    Args:
        path: The destination; its folder is created.
        mode: ``"w"`` (text, UTF-8 unless ``encoding`` is given) or ``"wb"``.
        what: What is written, for the error message (``"the result"``, ...).
        **open_args: Passed to :func:`open` (``newline=""`` for CSV, ...).

    Raises:
        OutputError: The folder cannot be created, the destination is a
            folder, or writing failed (full disk, permissions); the
            destination is then unchanged and no temporary file is left.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode must be 'w' or 'wb', got {mode!r}")
    if mode == "w":
        open_args.setdefault("encoding", "utf-8")
    target = _destination(path)
    if target.is_dir():
        raise OutputError(f"{str(path)!r} is a folder; give a file name", source=str(path))
    if _is_special(target):  # a device or pipe: written in place
        try:
            with open(target, mode, **open_args) as stream:  # noqa: PTH123
                yield stream
        except OSError as exc:
            raise _failure(path, exc, what, None) from None
        return
    existed = target.exists()
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        temporary = target.parent / f".{target.name}.{secrets.token_hex(4)}.tmp"
        # 0o666 and the umask, as open() gives a new file (not mkstemp's 0o600).
        descriptor = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    except OSError as exc:
        raise _failure(path, exc, what, existed) from None
    try:
        with os.fdopen(descriptor, mode, **open_args) as stream:
            yield stream
            stream.flush()
            os.fsync(stream.fileno())
        if target.exists():  # keep the permissions of the file being replaced
            os.chmod(temporary, stat.S_IMODE(os.stat(target).st_mode))
        os.replace(temporary, target)
    except OSError as exc:
        _remove(temporary)
        raise _failure(path, exc, what, existed) from None
    except BaseException:
        _remove(temporary)
        raise


def _remove(path: Path) -> None:
    with contextlib.suppress(OSError):
        path.unlink()


def write_text(path: str | Path, text: str, what: str = "the file") -> Path:
    """Write ``text`` (UTF-8) to ``path`` whole or not at all; returns ``path``."""
    with atomic_output(path, "w", what) as stream:
        stream.write(text)
    return Path(path)


def write_bytes(path: str | Path, data: bytes, what: str = "the file") -> Path:
    """Write ``data`` to ``path`` whole or not at all; returns ``path``."""
    with atomic_output(path, "wb", what) as stream:
        stream.write(data)
    return Path(path)
