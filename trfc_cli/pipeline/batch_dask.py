"""The Dask side of `trfc batch`: a client of a running scheduler or of a local cluster.

Imported only when a batch runs: Dask is an optional dependency (``pip install 'trfc[batch]'``).
"""

from __future__ import annotations

import contextlib
import logging
import signal
import socket
import warnings
from collections.abc import Iterator

import dask
from distributed import Client, LocalCluster
from distributed.diagnostics.plugin import WorkerPlugin
from trfc.errors import TrfcError, UsageError
from trfc.pipeline.batch import DASK_ALLOWED_FAILURES, MISSING_DASK, local_workers


@contextlib.contextmanager
def dask_client(scheduler: str | None, workers: int | None) -> Iterator[Client]:
    """A Dask client of `scheduler`, or of a local cluster of `workers` processes.

    The local cluster listens on 127.0.0.1 only (its dashboard on port 8787 when free), has
    one single-threaded worker process per core unless told, and hands each worker one log
    at a time.

    Raises:
        UsageError: Dask is not installed, or `workers` is below 1.
        TrfcError: the scheduler cannot be reached.
    """
    try:  # again here: a test (or a broken install) may hide the modules imported above
        import distributed  # noqa: F401, PLC0415
    except ImportError as err:
        raise UsageError(MISSING_DASK.format(name=err.name)) from err
    if workers is not None and workers < 1:
        raise UsageError(f"--workers {workers}: give at least 1")
    quiet = logging.getLogger("distributed")
    level = quiet.level
    quiet.setLevel(logging.CRITICAL)  # the batch reports each log itself; Dask's lines garble bars
    try:
        if scheduler is not None:
            try:
                client = Client(scheduler, timeout="10s")
            except (OSError, TimeoutError) as err:
                raise TrfcError(
                    f"cannot reach the Dask scheduler at {scheduler} ({err}); start one with "
                    "'dask scheduler' and workers with 'dask worker ADDRESS'"
                ) from err
            with client:
                yield client
            return
        config = {
            # Dask counts a death against every task queued on the dying worker, innocent
            # ones too: the start count (`run_job`) limits the retries, this only backs it up
            "distributed.scheduler.allowed-failures": DASK_ALLOWED_FAILURES,
            # one log per single-threaded worker at a time: none waits behind a long one
            "distributed.scheduler.worker-saturation": 1.0,
            # the nannies' MALLOC_TRIM_THRESHOLD_ also fixes glibc's mmap threshold: each
            # array over 128 KiB is then mapped fresh and faulted in page by page (10x the
            # page faults, a third more CPU time per ten-minute log on a worker): the
            # workers get the allocator `trfc analyze` has
            "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
        }
        with dask.config.set(config), warnings.catch_warnings():
            # another program may take port 8787 after `_dashboard_address` found it free:
            # Dask then serves the dashboard on another port, as wanted, but warns, and
            # drops the socket of its failed try unclosed
            warnings.filterwarnings("ignore", r"Port \d+ is already in use", UserWarning)
            warnings.filterwarnings("ignore", r"unclosed <socket", ResourceWarning)
            cluster = LocalCluster(
                n_workers=workers or local_workers(),
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=_dashboard_address(),
                silence_logs=logging.CRITICAL,
            )
        with cluster, Client(cluster) as client:
            client.register_plugin(IgnoreInterrupts(), name="trfc-ignore-sigint")
            yield client
    finally:
        quiet.setLevel(level)


class IgnoreInterrupts(WorkerPlugin):
    """The local cluster's workers ignore SIGINT.

    Ctrl-C in a terminal reaches every process of the batch; the driver alone handles it
    (cancels, closes the cluster, whose nannies stop the workers) instead of every worker
    printing a KeyboardInterrupt traceback. Restarted workers get the plugin too.
    """

    idempotent = True

    def setup(self, worker: object) -> None:
        """Ignore SIGINT in this worker process (its event loop runs in the main thread)."""
        del worker
        with contextlib.suppress(ValueError):  # not the main thread: leave it as it is
            signal.signal(signal.SIGINT, signal.SIG_IGN)


def _dashboard_address() -> str:
    """Dask's usual dashboard port on 127.0.0.1 when it is free, else any free one."""
    with socket.socket() as probe:
        try:
            probe.bind(("127.0.0.1", 8787))
        except OSError:
            return "127.0.0.1:0"
    return "127.0.0.1:8787"
