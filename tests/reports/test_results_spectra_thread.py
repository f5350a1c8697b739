"""The spectra files are written on threads beside the results: one set still, errors as before."""

import errno
import threading

import pytest
from trfc.errors import OutputError
from trfc.pipeline.analyze import analyze_log
from trfc.reports import results
from trfc.reports.results import write_results

from tests.helpers import simulated


@pytest.fixture(scope="module")
def analysis():
    log, _ = simulated(profile=((0.0, 0.8),), duration_s=6.0, noise=0.02, seed=3)
    return analyze_log(log)


def test_the_spectra_are_written_beside_the_results(analysis, tmp_path, monkeypatch):
    writers = []
    spectra = results.write_spectra

    def on_thread(*args):
        writers.append((threading.current_thread(), args[2]))
        return spectra(*args)

    monkeypatch.setattr(results, "write_spectra", on_thread)
    written = write_results(analysis, tmp_path / "out")
    assert writers and all(thread is not threading.main_thread() for thread, _ in writers)
    # one task per subsystem, side by side (each writes its spectra and windows files)
    assert sorted(subsystems for _, subsystems in writers) == [("steering",), ("wheel",)]
    assert [p.name for p in written] == list(results.RESULT_FILES)  # the names in their order
    assert all(p.is_file() for p in written)


def test_a_failure_of_the_spectra_thread_leaves_nothing(analysis, tmp_path, monkeypatch):
    def full(*_args):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(results, "write_spectra", full)
    out = tmp_path / "out"
    with pytest.raises(
        OutputError,
        match=rf"^{out}: no space left on the device; free some or choose another output path$",
    ):
        write_results(analysis, out)
    assert list(tmp_path.iterdir()) == []  # neither the folder nor a temporary one
