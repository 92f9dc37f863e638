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

# Lines of C++ libraries' exception texts that locate the library's own
# source (Coal, Pinocchio: "From file: .../assimp.cpp", "in function: ...",
# "at line: 91") or give generic advice: they say nothing about the input.
_LIBRARY_NOISE = ("from file:", "in function:", "at line:", "hint:")


def library_message(exc: BaseException) -> str:
    """The part of a library exception's text that is about the input, on one line.

    ``"From file: /src/assimp.cpp / in function: ... / message: Could not
    load resource x.stl / File is empty"`` becomes ``"Could not load resource
    x.stl: File is empty"``; the exception's type name if nothing is left.
    """
    lines = []
    for line in str(exc).splitlines():
        line = line.strip()
        if not line or line.lower().startswith(_LIBRARY_NOISE):
            continue
        lines.append(line.removeprefix("message:").strip())
    return ": ".join(line.rstrip(".") for line in lines if line) or type(exc).__name__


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
