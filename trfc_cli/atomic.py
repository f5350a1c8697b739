"""Write files so that a reader sees the old file or the complete new one, never a half."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from trfc.errors import InputFileError, OutputExistsError


def check_writable(path: Path, *, force: bool) -> None:
    """Refuse to replace an existing `path` unless `force`, and require its folder to exist.

    Raises:
        OutputExistsError: `path` exists and `force` is false.
        InputFileError: the parent folder does not exist.
    """
    if path.exists() and not force:
        raise OutputExistsError(f"{path} exists; pass --force to replace it or choose another name")
    if not path.parent.is_dir():
        raise InputFileError(f"{path.parent}: no such folder for the output; create it first")


@contextlib.contextmanager
def atomic_path(path: Path, *, force: bool) -> Iterator[Path]:
    """Yield a temporary path beside `path`; on success it replaces `path` in one rename.

    On an exception the temporary file is removed and `path` is left as it was.
    """
    check_writable(path, force=force)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        tmp.chmod(0o644)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
