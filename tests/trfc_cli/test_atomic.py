"""The swap of a results set holds Ctrl-C back until it is done, whichever thread gets it."""

import os
import signal
import threading
import time

import pytest
from trfc.atomic import _no_interrupt


def _swap_with_ctrl_c(reached: list[str]) -> None:
    with _no_interrupt():
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.2)  # time for the kernel's choice of thread to take it and trip Python's flag
        sum(range(1000))  # calls and loops: where Python runs a pending handler
        reached.append("end of block")


@pytest.fixture
def python_sigint():
    """Python's own Ctrl-C handler for the test, whatever an earlier test or library left.

    `_no_interrupt` holds back only a Python-level handler: under a handler set in C (e.g. by
    a library while a leftover thread of an earlier test works) or SIG_IGN it just runs the
    block, and the Ctrl-C this test sends would not come back as KeyboardInterrupt. The test
    failed so a few times in full runs on a loaded machine, never alone.
    """
    before = signal.getsignal(signal.SIGINT)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    if before is not None:
        signal.signal(signal.SIGINT, before)


@pytest.mark.usefixtures("python_sigint")
def test_ctrl_c_waits_for_the_block_while_another_thread_runs():
    # Masking SIGINT in the main thread (the old way) sends it to the other thread; Python
    # then still raised KeyboardInterrupt in the main thread, inside the block.
    idle = threading.Event()
    other = threading.Thread(target=idle.wait)
    other.start()
    reached: list[str] = []
    try:
        with pytest.raises(KeyboardInterrupt):
            _swap_with_ctrl_c(reached)
    finally:
        idle.set()
        other.join()
    assert reached == ["end of block"]  # the interrupt came after the block, not inside it


def test_no_ctrl_c_leaves_the_handler_as_it_was():
    before = signal.getsignal(signal.SIGINT)
    with _no_interrupt():
        pass
    assert signal.getsignal(signal.SIGINT) is before


def test_outside_the_main_thread_the_block_just_runs():
    ran = []

    def work():
        with _no_interrupt():  # signal.signal would raise ValueError here
            ran.append(threading.current_thread().name)

    worker = threading.Thread(target=work, name="worker")
    worker.start()
    worker.join()
    assert ran == ["worker"]
