"""The project's own exceptions.

Every error caused by the user's input is a :class:`InputError` (a
``ValueError``) whose message names the file, the field and the value, so the
CLI can print it on one line and exit with code 2.
"""

from __future__ import annotations


class VarplanError(Exception):
    """Base class of every exception varplan_pin raises on purpose."""


class InputError(VarplanError, ValueError):
    """Bad input: a file, field or value that cannot be used.

    The message is one line (whitespace, newlines included, is collapsed), at
    most :data:`MAX_MESSAGE` characters: the CLI prints it as it is.

    Args:
        message: What is wrong and what is expected.
        source: The file (or object) the value came from, if any.
        field: Dotted path of the field inside ``source``, if any.
    """

    def __init__(self, message: str, source: str | None = None, field: str | None = None):
        self.source = source
        self.field = field
        where = ""
        if source:
            where += f"{source}: "
        if field:
            where += f"{field}: "
        text = " ".join(f"{where}{message}".split())
        if len(text) > MAX_MESSAGE:
            text = text[: MAX_MESSAGE - 3] + "..."
        super().__init__(text)


MAX_MESSAGE = 600  # characters of an InputError message


class OutputError(VarplanError, OSError):
    """An output file could not be written (full disk, permissions, a folder in
    the way); nothing was written to it (see :mod:`varplan_pin.core.files`).

    The message is one line naming the file, as for :class:`InputError`.
    """

    def __init__(self, message: str, source: str | None = None):
        self.source = source
        self.field = None
        where = f"{source}: " if source else ""
        super().__init__(" ".join(f"{where}{message}".split()))

    def __str__(self) -> str:
        return self.args[0]


class SolverNotFound(VarplanError, ValueError):
    """The requested solver backend is unknown or not installed."""
