"""Write files, and sets of files, so that a reader sees the old or the complete new, never a mix.

A file is written to a temporary file beside it and renamed into place (`atomic_path`). A
set of files (an analysis folder) is written into a temporary folder beside the target and
swapped with it in one atomic exchange (`AtomicFolder`); temporary folders left by killed
runs are removed by the next run that writes beside them.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import shutil
import signal
import sys
import tempfile
import threading
from collections.abc import Iterator, Sequence
from pathlib import Path
from types import TracebackType

from trfc.errors import InputFileError, OutputError, OutputExistsError, writing

PARTIAL = ".trfc-partial"
"""Suffix of the temporary folder of a set: ``.<name>.<pid>.<random>.trfc-partial``."""


def check_writable(path: Path, *, force: bool) -> None:
    """Refuse to replace an existing `path` unless `force`, and require its folder to exist.

    Raises:
        OutputExistsError: `path` exists and `force` is false.
        OutputError: `path` is a folder.
        InputFileError: the parent folder does not exist.
    """
    if path.is_dir():
        raise OutputError(f"{path}: is a folder, not a file; give a file name")
    if path.exists() and not force:
        raise OutputExistsError(f"{path} exists; pass --force to replace it or choose another name")
    if not path.parent.is_dir():
        _refuse_file_in_path(path)
        raise InputFileError(f"{path.parent}: no such folder for the output; create it first")


@contextlib.contextmanager
def atomic_path(path: Path, *, force: bool) -> Iterator[Path]:
    """Yield a temporary path beside `path`; on success it replaces `path` in one rename.

    On an exception the temporary file is removed and `path` is left as it was; OS errors
    become an `OutputError` naming the path.
    """
    check_writable(path, force=force)
    with writing(path):
        fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        os.close(fd)
        tmp = Path(tmp_name)
        try:
            yield tmp
            tmp.chmod(0o644)
            tmp.replace(path)
        finally:
            tmp.unlink(missing_ok=True)


def _refuse_file_in_path(path: Path) -> None:
    """Raise `OutputError` if a folder above `path` is an existing file."""
    for part in path.parents:
        if part.exists():
            if not part.is_dir():
                raise OutputError(
                    f"{path}: {part} is a file, not a folder; choose another output path"
                )
            return


class AtomicFolder:
    """A context manager: an empty temporary folder that takes the place of `folder` at once.

    ``with AtomicFolder(folder, names=..., force=...) as tmp:`` write the set into `tmp`; on a
    normal exit it is swapped with `folder` (`replaced` becomes true), on an exception it is
    removed and `folder` is left as it was.

    `names` are the files a set may hold: an existing `folder` holding only those is
    replaced (with `force`), one holding anything else is refused, so no user file is ever
    swapped away. The swap is one `renameat2(RENAME_EXCHANGE)` where the system has it
    (Linux), else two renames. Leftovers of killed runs beside `folder` are removed first.
    """

    def __init__(self, folder: Path, *, names: Sequence[str], force: bool) -> None:
        """Check that the set can go to `folder`.

        Raises:
            OutputExistsError: `folder` holds a set and `force` is false, or other files.
            OutputError: a file stands where the folder or one above it should be.
        """
        if folder.exists() and not folder.is_dir():
            raise OutputError(
                f"{folder}: is a file, not a folder; give a new folder or one trfc wrote"
            )
        _refuse_file_in_path(folder)
        held = _contents(folder)
        foreign = sorted(n for n in held if n not in names and not _is_temporary(n))
        if foreign:
            more = ", ..." if len(foreign) > 3 else ""  # noqa: PLR2004
            raise OutputExistsError(
                f"{folder} holds files trfc did not write ({', '.join(foreign[:3])}{more}); "
                "give a folder of its own"
            )
        ours = [n for n in names if n in held]
        if ours and not force:
            raise OutputExistsError(
                f"{folder} already holds results ({', '.join(ours)}); "
                "pass --force to replace them or choose another folder with -o"
            )
        self.folder = folder
        self.replaced = False
        """True once the new set is in place."""
        self._tmp: Path | None = None

    def __enter__(self) -> Path:
        """Create and return the temporary folder beside `folder`.

        Raises:
            OutputError: the folder cannot be created (permission, full disk).
        """
        with writing(self.folder):
            self.folder.parent.mkdir(parents=True, exist_ok=True)
            remove_leftovers(self.folder)
            self._tmp = Path(
                tempfile.mkdtemp(
                    prefix=f".{self.folder.name}.{os.getpid()}.",
                    suffix=PARTIAL,
                    dir=self.folder.parent,
                )
            )
        return self._tmp

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        """Swap the new set in on success; remove the temporary folder in any case.

        Raises:
            OutputError: the swap failed (the old set stays).
        """
        tmp = self._tmp
        if tmp is None:
            return
        try:
            if exc_type is None:
                with writing(self.folder), _no_interrupt():
                    tmp.chmod(0o755)
                    if self.folder.is_dir():
                        _exchange(tmp, self.folder)  # tmp now holds the old set
                    else:
                        tmp.rename(self.folder)
                    self.replaced = True
        finally:
            shutil.rmtree(tmp, ignore_errors=True)


@contextlib.contextmanager
def _no_interrupt() -> Iterator[None]:
    """Hold Ctrl-C (SIGINT) back until the block is done, then raise it.

    Python runs signal handlers in the main thread only, at its next bytecode, whichever
    thread the kernel gave the signal to; so masking the signal in this thread
    (`signal.pthread_sigmask`) is not enough while other threads (BLAS, Arrow, thread pools)
    run: the handler would still raise inside the block. The Python-level handler is swapped
    for one that notes the signal instead. Outside the main thread no handler runs, so there
    is nothing to hold back.
    """
    previous = signal.getsignal(signal.SIGINT)
    if threading.current_thread() is not threading.main_thread() or previous is None:
        yield  # None: a handler set outside Python, which cannot be put back from here
        return
    noted: list[int] = []
    signal.signal(signal.SIGINT, lambda signum, _frame: noted.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if noted:
            signal.raise_signal(signal.SIGINT)  # to the handler the block held it back from


def _contents(folder: Path) -> list[str]:
    try:
        return [entry.name for entry in folder.iterdir()]
    except (FileNotFoundError, NotADirectoryError):
        return []


def _is_temporary(name: str) -> bool:
    """A temporary file of `atomic_path` (``.<name>.<random>.tmp``)."""
    return name.startswith(".") and name.endswith(".tmp")


def remove_leftovers(folder: Path) -> list[Path]:
    """Remove the temporary folders killed runs left beside `folder`; return them.

    Only folders named as `AtomicFolder` names them, for `folder`, whose process is gone.
    """
    removed = []
    prefix = f".{folder.name}."
    for entry in _contents(folder.parent):
        if not (entry.startswith(prefix) and entry.endswith(PARTIAL)):
            continue
        pid = entry[len(prefix) :].split(".", 1)[0]
        if not pid.isdigit() or _alive(int(pid)):
            continue
        path = folder.parent / entry
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path, ignore_errors=True)
            removed.append(path)
    return removed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's live process
    return True


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> None:
    """Swap the folders `a` and `b` atomically where the system can, else in two renames."""
    if sys.platform == "linux":
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = getattr(libc, "renameat2", None)
        if renameat2 is not None:
            done = renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
            if done == 0:
                return
            code = ctypes.get_errno()
            if code not in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
                raise OSError(code, os.strerror(code), str(b))
    aside = a.with_name(a.name.removesuffix(PARTIAL) + ".old" + PARTIAL)
    b.rename(aside)
    a.rename(b)
    aside.rename(a)
