"""Waiting for the processes a test started to stop."""

from __future__ import annotations

import psutil


def still_running(processes: list[psutil.Process], *, timeout: float) -> list[psutil.Process]:
    """The `processes` still running after `timeout` seconds [s].

    A zombie has stopped: only its reaping is left, which falls to PID 1 once its parent is
    gone (and a container's PID 1 may never do it), so it does not count.
    """
    _, alive = psutil.wait_procs(processes, timeout=timeout)
    return [p for p in alive if not _zombie(p)]


def _zombie(process: psutil.Process) -> bool:
    try:
        return bool(process.status() == psutil.STATUS_ZOMBIE)
    except psutil.NoSuchProcess:
        return True
