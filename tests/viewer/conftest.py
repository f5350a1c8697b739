import shutil
import socket

import pytest
from trfc.cli.demo import run_demo
from trfc.viewer.dashboard import Dashboard


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="session")
def demo(tmp_path_factory):
    result = run_demo(tmp_path_factory.mktemp("view") / "d")
    shutil.copytree(result.folder / "paper", result.folder / "copy")  # a second folder to compare
    return result


@pytest.fixture
def dashboard(demo):
    board = Dashboard(demo.folder / "paper", port=free_port(), compare=[demo.folder / "copy"])
    yield board
    board.stop()
