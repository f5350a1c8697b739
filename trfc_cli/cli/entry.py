"""The `trfc` command's entry point: Ctrl-C is in trfc's hands before anything else runs.

`main` installs trfc's SIGINT handler first (before typer and the command module are
imported), then runs the command. From then on until the process exits, Ctrl-C gives exit
code 130 and one line on stderr, ``trfc: interrupted: <what was and was not written>``
(`say_interrupted`; a command says what it leaves through `user_errors`, else the line says
what is true at any moment: `leaves`). Three things of the interpreter and its libraries
would break that, and are handled here:

- CPython marks a KeyboardInterrupt that leaves code run by ``exec()`` or ``eval()`` of a
  string as unhandled (``_Py_UnhandledKeyboardInterrupt``, tested by exact type) and keeps the
  mark even when the program catches it; at exit ``python -m trfc`` then kills itself with
  SIGINT (exit -2 after the message). dataclasses and namedtuple make their methods that way,
  so the command's imports hit it. The handler therefore raises `Interrupt`, a subclass:
  every ``except KeyboardInterrupt`` catches it, CPython's exact-type test does not.
- An extension module turns an interrupt during its import into another exception (pybind11's
  ``ImportError: initialization failed``, the interrupt as its cause): an exception caused by
  an interrupt counts as the interrupt (`caused_by_interrupt`).
- The interpreter's shut-down puts SIGINT back to the default action before it tears the
  modules down (seconds under load), and Ctrl-C then kills the process silently (exit -2);
  before that, a KeyboardInterrupt in an atexit function or a thread join prints a traceback.
  Once the command's outcome is decided and said, SIGINT is ignored (the shut-down keeps an
  ignored signal ignored): nothing is left to interrupt, and the exit code tells the outcome.

Before the handler exists (interpreter start-up and ``import trfc``, tens of milliseconds),
Ctrl-C acts as in any Python program. With ``TRFC_SAY_READY=1`` in the environment, `main`
prints `READY` on stderr once the handler is in place (tests wait for it).

The command's imports run without Python's cyclic garbage collector (`importing`), and what
exists when the command is done is frozen before the interpreter shuts down; OpenBLAS is held
to one thread before numpy loads it (`one_blas_thread`), and typer builds only the command
run (`only_invoked`). All for start-up time (issue 16); the results do not depend on them.
"""

from __future__ import annotations

import atexit
import contextlib
import copy
import gc
import os
import signal
import sys
import threading
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Iterator, Sequence
    from types import FrameType

    import typer

READY = "trfc: ready"
"""The line `main` prints on stderr once its handler is in place, if TRFC_SAY_READY is set."""
INTERRUPTED_EXIT_CODE = 130
"""Exit code after Ctrl-C (128 + SIGINT, as shells report it)."""
NOTHING_WRITTEN = "nothing written"
"""What Ctrl-C leaves before a command has started its work."""


class Interrupt(KeyboardInterrupt):
    """Ctrl-C (SIGINT), as trfc's handler raises it (see the module docstring for why)."""


class _Run:
    """What this process's command has been told and has said about Ctrl-C."""

    interrupted = False
    """A SIGINT reached trfc's handler."""
    said = False
    """The ``trfc: interrupted: ...`` line was printed."""
    leaves = NOTHING_WRITTEN
    """What a Ctrl-C now leaves, when no command says more (set by `user_errors`)."""


def _on_sigint(_signum: int, _frame: FrameType | None) -> None:
    _Run.interrupted = True
    raise Interrupt


def caused_by_interrupt(err: BaseException) -> bool:
    """True if `err` is an interrupt or was raised because of one (its cause or context)."""
    seen: set[int] = set()
    todo: list[BaseException] = [err]
    while todo:
        current = todo.pop()
        if id(current) in seen:
            continue
        seen.add(id(current))
        if isinstance(current, KeyboardInterrupt):
            return True
        todo.extend(e for e in (current.__cause__, current.__context__) if e is not None)
    return False


def set_leaves(what: str) -> None:
    """Say what a Ctrl-C from now on leaves, unless a command's own message says more."""
    _Run.leaves = what


def say_interrupted(what: str) -> None:
    """Print ``trfc: interrupted: <what>`` on stderr (the one line of an interrupted run)."""
    _Run.said = True
    print(f"trfc: interrupted: {what}", file=sys.stderr, flush=True)  # noqa: T201


@contextlib.contextmanager
def importing() -> Iterator[None]:
    """Run the imports inside without the cyclic garbage collector, then freeze what exists.

    Importing typer, numpy, pandas and pyarrow makes some hundred thousand objects that live
    until the process ends (functions, classes, docstrings). The collector, started by
    allocation counts, walks them again and again while they are made, and once more while
    the interpreter shuts down: measured here 0.13 s of `trfc analyze`'s imports and
    0.25-0.3 s of its shut-down, nothing collected (they are modules' objects, not garbage).
    `gc.freeze` moves every object that exists to the permanent generation, which later
    collections skip; the collector then runs as before for what the command makes.
    """
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        gc.freeze()
        if enabled:
            gc.enable()


BLAS_THREADS = "OPENBLAS_NUM_THREADS"
"""The variable OpenBLAS (numpy's and scipy's wheels) reads once, when it is loaded."""


def one_blas_thread() -> None:
    """Have OpenBLAS start one thread, unless the environment says how many.

    trfc's linear algebra is many small matrices, for which OpenBLAS uses one thread anyway
    (`identify.parallel` holds it to one while it runs); its pool of workers, started when
    numpy is imported, only costs: measured 0.03 s CPU of ``python -c "import numpy"`` and
    0.05-0.07 s of `trfc analyze` on a 60 s log, and on two cores its idle workers compete
    with trfc's own threads. The outputs are byte for byte the same.
    """
    os.environ.setdefault(BLAS_THREADS, "1")


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_command() -> int | str | None:
    """Run the typer app; return its exit status (typer ends with SystemExit)."""
    with importing():
        from trfc.cli.app import app  # noqa: PLC0415 - after the handler: typer takes a while

    try:
        only_invoked(app, sys.argv[1:])(prog_name="trfc")
    except SystemExit as end:
        return end.code
    return 0  # pragma: no cover - typer exits itself


def only_invoked(app: typer.Typer, args: Sequence[str]) -> typer.Typer:
    """`app` with only the command that `args` begin with (`app` itself if they do not).

    On every run, typer makes the click command of each of the app's commands: their
    annotations evaluated and every parameter built, 0.02-0.025 s CPU measured here, of
    which the command run needs a quarter (start-up, issue 16). A command's own help, usage
    and errors name the command alone, so they read the same; ``trfc --help`` and a
    mistyped command, which list or suggest the others, get the whole app.
    """
    from typer.main import get_command_name  # noqa: PLC0415 - typer is loaded with the app

    first = args[0] if args else ""
    commands = [
        c
        for c in app.registered_commands
        if first == (c.name or get_command_name(c.callback.__name__ if c.callback else ""))
    ]
    if len(commands) != 1 or app.registered_groups:
        return app
    one = copy.copy(app)
    one.registered_commands = commands
    return one


def main() -> None:
    """Entry point of the `trfc` console script and of ``python -m trfc``."""
    signal.signal(signal.SIGINT, _on_sigint)
    one_blas_thread()
    status: int | str | None
    try:
        if os.environ.get("TRFC_SAY_READY"):
            print(READY, file=sys.stderr, flush=True)  # noqa: T201
        status = _run_command()
        _ignore_sigint()
    except BaseException as err:
        if not caused_by_interrupt(err):
            raise
        status = INTERRUPTED_EXIT_CODE
        _ignore_sigint()
    if _Run.interrupted:
        # typer turns an interrupt outside the commands' `user_errors` into a silent exit 130
        status = INTERRUPTED_EXIT_CODE
        if not _Run.said:
            say_interrupted(_Run.leaves)
    # the shut-down's collections need not walk what the command left (see `importing`): an
    # object trfc must finish (a file, a temporary folder) is finished by its `with` block
    gc.freeze()
    if sys._getframe(1).f_globals.get("__name__") == "__main__":  # noqa: SLF001 - the caller
        end_process(status)
    sys.exit(status)


def end_process(status: int | str | None) -> None:
    """End the process with exit status `status`, skipping the teardown of the modules.

    Once the command is done, the interpreter's shut-down joins threads, runs the atexit
    functions, then deletes every module and object: numpy's, pandas' and pyarrow's
    hundred thousand, 35-60 ms of `trfc analyze` measured here (issue 16). Nothing of
    trfc's waits for that (its files and folders are finished by their `with` blocks), so
    when only the main thread runs this flushes the standard streams, runs the atexit
    functions and ends the process with `os._exit`. Otherwise (threads still running, a
    message for a status, a stream that cannot be flushed, e.g. a closed pipe) it returns,
    and the caller exits as usual. `main` does this only when called from the program's
    ``__main__`` (the console script, ``python -m trfc``): a caller that catches SystemExit
    to go on, in the same process, gets it as before.
    """
    if not (status is None or isinstance(status, int)) or threading.active_count() > 1:
        return
    try:
        sys.stdout.flush()
        sys.stderr.flush()
        atexit._run_exitfuncs()  # noqa: SLF001 - what the shut-down would run, in its order
        sys.stdout.flush()
        sys.stderr.flush()
    except (OSError, ValueError):  # a closed or broken stream: the interpreter reports it
        return
    os._exit(status or 0)
