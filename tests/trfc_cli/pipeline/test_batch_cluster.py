"""The batch against a running cluster: `dask scheduler` and `dask worker` as separate processes.

Everything listens on 127.0.0.1 only; every process started here is stopped (and checked gone)
at the end of the test.
"""

import contextlib
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
from trfc.errors import TrfcError
from trfc.pipeline.analyze import AnalysisSettings
from trfc.pipeline.batch import WORKER_DIED, find_logs, run_batch
from trfc.pipeline.batch_store import MANIFEST

from tests.processes import still_running
from tests.trfc_cli.pipeline.batch_logs import dying_job, simulate_logs

ROOT = Path(__file__).resolve().parents[3]
DASK = Path(sys.executable).with_name("dask")
WORKER_CONFIG = """\
distributed:
  nanny:
    pre-spawn-environ:
      MALLOC_TRIM_THRESHOLD_: null
"""
"""The README's Dask configuration for workers that run trfc batch."""


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_for_port(port, process, timeout_s=60.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if process.poll() is not None:
            pytest.fail(f"dask scheduler exited with {process.returncode}")
        with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), 0.5):
            return
        time.sleep(0.2)
    pytest.fail(f"dask scheduler did not listen on 127.0.0.1:{port} within {timeout_s} s")


@contextlib.contextmanager
def dask_cluster(tmp_path, workers=2):
    """A scheduler and `workers` single-threaded workers (with nannies), as `dask` commands.

    The workers read the Dask configuration the README gives for them (WORKER_CONFIG).
    """
    port = _free_port()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}  # the workers import tests' jobs by name
    config = tmp_path / "dask-config"
    config.mkdir()
    (config / "trfc.yaml").write_text(WORKER_CONFIG)
    started = []
    logs = []

    def start(name, env, args):
        log = (tmp_path / f"{name}.log").open("w")
        logs.append(log)
        process = subprocess.Popen(
            [str(DASK), *args], env=env, stdout=log, stderr=subprocess.STDOUT, cwd=tmp_path
        )
        started.append(process)
        return process

    try:
        scheduler = start(
            "scheduler",
            env,
            [
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                str(port),
                "--dashboard-address",
                "127.0.0.1:0",
            ],
        )
        _wait_for_port(port, scheduler)
        address = f"tcp://127.0.0.1:{port}"
        for k in range(workers):
            start(
                f"worker{k}",
                {**env, "DASK_CONFIG": str(config)},
                [
                    "worker",
                    address,
                    "--nworkers",
                    "1",
                    "--nthreads",
                    "1",
                    "--host",
                    "127.0.0.1",
                    "--no-dashboard",
                    "--death-timeout",
                    "30",
                ],
            )
        from distributed import Client  # noqa: PLC0415

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(workers, timeout=120)
            trim = client.run(lambda: os.environ.get("MALLOC_TRIM_THRESHOLD_"))
        # the README's worker configuration takes Dask's MALLOC_TRIM_THRESHOLD_ away (see
        # trfc.pipeline.batch_dask); the workers would have it without
        assert list(trim.values()) == [None] * workers
        yield address
    finally:
        family = []
        for process in started:
            with contextlib.suppress(psutil.NoSuchProcess):
                family += [
                    psutil.Process(process.pid),
                    *psutil.Process(process.pid).children(recursive=True),
                ]
        for process in reversed(started):  # workers first, then the scheduler
            process.terminate()
        alive = still_running(family, timeout=60)  # a nanny under heavy load took over 30 s
        for process in alive:
            process.kill()
        for process in started:
            with contextlib.suppress(subprocess.TimeoutExpired):
                process.wait(timeout=10)
        for log in logs:
            log.close()
        assert alive == [], f"processes that did not stop on SIGTERM: {alive}"


def test_batch_on_a_running_scheduler_with_worker_deaths(tmp_path):
    logs = tmp_path / "logs"
    (snow,) = simulate_logs(logs, ("snow.mcap",))
    for name in ("crash.mcap", "flaky.mcap"):
        shutil.copy(snow, logs / name)
    seen = []
    with dask_cluster(tmp_path) as address:
        result = run_batch(
            find_logs([str(logs)]),
            tmp_path / "out",
            job=dying_job,
            settings=AnalysisSettings(),
            scheduler=address,
            on_progress=seen.append,
        )
    status = {Path(r.log).name: (r.status, r.error) for r in result.records}
    # the scheduler keeps Dask's default allowed-failures (3): the start count in OUT is what
    # stops the crashing log after one retry
    assert status == {
        "crash.mcap": ("failed", WORKER_DIED),
        "flaky.mcap": ("ok", None),
        "snow.mcap": ("ok", None),
    }
    assert result.workers == 2
    assert seen[0].dashboard.startswith("http://127.0.0.1:")
    assert seen[0].dashboard.endswith("/status")
    assert [p.done for p in seen[1:]] == [1, 2, 3]
    assert (tmp_path / "out" / result.records[0].key).is_dir() or result.records[
        0
    ].status == "failed"
    assert not list((tmp_path / "out" / MANIFEST).glob("*.starts"))


def test_an_unreachable_scheduler_is_a_one_line_error(tmp_path):
    log = tmp_path / "a.mcap"
    log.write_text("")
    port = _free_port()  # nothing listens there
    with pytest.raises(
        TrfcError,
        match=rf"^cannot reach the Dask scheduler at tcp://127.0.0.1:{port} \(.*\); start one with 'dask scheduler' and workers with 'dask worker ADDRESS'$",
    ):
        run_batch(
            [log],
            tmp_path / "out",
            job=dying_job,
            settings=AnalysisSettings(),
            scheduler=f"tcp://127.0.0.1:{port}",
        )
