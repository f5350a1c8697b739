"""A selection sends only the charts whose content changed (each chart sent is redrawn)."""

from types import SimpleNamespace

import numpy as np
import viser
from trfc.viewer import charts
from trfc.viewer.dashboard import Session, same_data, update_chart
from trfc.viewer.folder import load_results
from trfc.viewer.window import spectrum_row

from tests.viewer.conftest import free_port


class Recorder:
    """A chart handle that counts what it is sent."""

    def __init__(self, data):
        self._data = data
        self.sent = 0

    @property
    def data(self):
        return self._data

    @data.setter
    def data(self, value):
        self._data = value
        self.sent += 1


def test_same_data_compares_every_array_with_its_gaps():
    a = (np.arange(4.0), np.array([1.0, np.nan, 3.0, 4.0]))
    assert same_data(a, tuple(x.copy() for x in a))  # NaN gaps in the same places: equal
    assert not same_data(a, (a[0], np.array([1.0, 2.0, 3.0, 4.0])))  # a gap filled
    assert not same_data(a, (a[0], np.array([1.0, np.nan, 3.0, 4.5])))
    assert not same_data(a, a[:1])  # a series fewer
    assert not same_data(a, (a[0], a[1][:3]))  # a point fewer


def test_update_chart_sends_only_a_change():
    handle = Recorder((np.arange(3.0), np.ones(3)))
    assert not update_chart(handle, (np.arange(3.0), np.ones(3)))
    assert handle.sent == 0
    assert update_chart(handle, (np.arange(3.0), np.full(3, 2.0)))
    assert handle.sent == 1
    np.testing.assert_array_equal(handle.data[1], 2.0)


def test_update_chart_on_a_viser_chart_compares_what_viser_keeps():
    # viser stores a chart's data cast to its own arrays: the comparison must see through it
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        x, y = np.linspace(0.0, 1.0, 5), np.array([1.0, np.nan, 3.0, 4.0, 5.0])
        handle = server.gui.add_uplot(
            (x, y), (viser.uplot.Series(label="x"), viser.uplot.Series(label="y"))
        )
        assert not update_chart(handle, (x.copy(), y.copy()))
        assert update_chart(handle, (x, y + 1))
        assert not update_chart(handle, (x, y + 1))
    finally:
        server.stop()


def _session(results, index):
    """A `Session` without a browser: its selection state and recording handles."""
    session = Session.__new__(Session)
    session.results, session.index, session.compare = results, index, None
    session.window_text = SimpleNamespace(content="")
    session.diagnostics = {name: SimpleNamespace(content="") for name in results.spectra}
    session.frf = {
        name: tuple(Recorder(c.data) for c in charts.frf_charts(results, name, index, None))
        for name in results.spectra
    }
    session.traces = {
        name: tuple(Recorder(d) for d in charts.trace_data(results, name, index))
        for name in results.spectra
    }
    return session


def test_a_step_resends_only_the_subsystems_whose_spectrum_changed(demo):
    results = load_results(demo.folder / "paper")
    times = results.table["time_s"].to_numpy()
    rows = {
        name: np.array([spectrum_row(spec, t) for t in times])
        for name, spec in results.spectra.items()
    }
    # the demo keeps fewer spectra than windows (320 and 355 of 359): steps within one
    # stored spectrum exist for some subsystem, and steps that change it for every one
    kept = changed = 0
    for index in range(len(times) - 1):
        session = _session(results, index)
        session.index = index + 1
        session._show_window()
        assert session.window_text.content  # the window's text always follows
        for name in results.spectra:
            same = rows[name][index] == rows[name][index + 1]
            sent = [h.sent for h in (*session.frf[name], *session.traces[name])]
            if same:  # the same spectrum, models and traces: nothing to redraw
                assert sent == [0] * len(sent), (index, name)
                kept += 1
            else:  # another window's spectrum: every chart of the subsystem moves
                assert sent == [1] * len(sent), (index, name)
                changed += 1
    assert kept > 10
    assert changed > 300
