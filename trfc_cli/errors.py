"""The one family of exceptions trfc raises on purpose.

Every error a user can cause (a missing file, a malformed log, an unstable parameter set)
is a `TrfcError`; the CLI turns it into one line on stderr and a non-zero exit code. The
subclasses also derive from the matching builtin so that library callers can catch them
the way they would catch the builtin.

This module imports nothing from the project, so every layer (parsers included) may use it.
"""

from __future__ import annotations

import contextlib
import errno
from collections.abc import Iterator
from pathlib import Path


class TrfcError(Exception):
    """Base of all errors raised by trfc on bad input or impossible requests."""

    exit_code = 1


class UsageError(TrfcError, ValueError):
    """An option or argument has a value that cannot be used."""

    exit_code = 2


class InputFileError(TrfcError, OSError):
    """An input file is missing or cannot be read."""


class OutputExistsError(TrfcError, FileExistsError):
    """An output would overwrite an existing file; pass --force to replace it."""


class LogFormatError(TrfcError, ValueError):
    """A log file is malformed, truncated or of an unsupported kind."""


class ChannelError(TrfcError, KeyError):
    """A signal, topic, field or column that was asked for is not in the log."""

    def __str__(self) -> str:
        """Return the message without the quotes KeyError would add."""
        return str(self.args[0]) if self.args else ""


class ParameterError(TrfcError, ValueError):
    """A vehicle parameter set is malformed or describes an unstable model."""


@contextlib.contextmanager
def reading(path: Path, what: str = "file", *, hint: str = "") -> Iterator[None]:
    """Turn the OS errors of reading `path` (a `what`) into an `InputFileError` naming it.

    `hint` follows the message of a missing file, e.g. how to make one.
    """
    try:
        yield
    except FileNotFoundError as err:
        raise InputFileError(f"{path}: no such {what}{hint}") from err
    except IsADirectoryError as err:
        raise InputFileError(f"{path}: is a folder, not a {what}") from err
    except OSError as err:
        raise InputFileError(f"{path}: cannot read: {err.strerror}") from err


class OutputError(TrfcError, OSError):
    """An output cannot be written where it was asked for.

    A file stands where a folder should be, no permission, a full disk.
    """


class RunInterruptedError(TrfcError, KeyboardInterrupt):
    """The user stopped a run (Ctrl-C); the message says what was and was not written."""

    exit_code = 130


@contextlib.contextmanager
def writing(path: Path, *, hint: str = "choose another output path") -> Iterator[None]:
    """Turn the OS errors of writing `path` into an `OutputError` naming it and the fix."""
    try:
        yield
    except TrfcError:
        raise
    except OSError as err:
        if err.errno == errno.ENOSPC:
            raise OutputError(f"{path}: no space left on the device; free some or {hint}") from err
        if err.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
            raise OutputError(f"{path}: cannot write it ({err.strerror}); {hint}") from err
        if err.errno == errno.ENOTDIR:
            raise OutputError(
                f"{path}: a part of this path is a file, not a folder; {hint}"
            ) from err
        raise OutputError(f"{path}: cannot write it ({err.strerror}); {hint}") from err
