"""A progress bar over named steps, on stderr, only when stderr is a terminal."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator, Sequence

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn


@contextlib.contextmanager
def steps(names: Sequence[str], *, label: str) -> Iterator[Callable[[str], None]]:
    """Yield a callback to call with each step's name as it starts."""
    if not sys.stderr.isatty():
        yield lambda _name: None
        return
    console = Console(stderr=True)
    columns = (
        TextColumn(f"{label} [progress.description]{{task.description}}"),
        BarColumn(),
        TimeElapsedColumn(),
    )
    with Progress(*columns, console=console, transient=True) as progress:
        task = progress.add_task("", total=len(names))
        seen: list[str] = []

        def advance(name: str) -> None:
            if seen:
                progress.advance(task)
            seen.append(name)
            progress.update(task, description=name)

        yield advance
        progress.update(task, completed=len(names))
