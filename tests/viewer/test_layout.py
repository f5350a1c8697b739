"""The charts panel's width for the window: the rule, the tab's report, once per tab."""

import math
import time
import urllib.request

import pytest
from trfc.viewer import layout
from trfc.viewer.dashboard import CHARTS_WIDTH, MAIN_WIDTH
from viser._gui_handles import PanelHandle

from tests.viewer.test_access import RawClient, _origin, _refused, _session, _wait, _ws


@pytest.mark.parametrize(
    ("window", "charts", "view"),
    [
        (1280, 540, 412),  # the least: the layout of before, the view a third (32 %)
        (1600, 739, 533),  # the view a third; it was 732 px (46 %) with the fixed panels
        (1920, 800, 792),  # the widest charts; the rest to the view
        (900, 540, 32),  # too narrow for both panels: they keep their width (user's to fold)
    ],
)
def test_the_view_keeps_a_third_of_the_window(window, charts, view):
    width = layout.charts_width(window, MAIN_WIDTH, CHARTS_WIDTH)
    assert width == charts
    assert window - MAIN_WIDTH - layout.DOCK_CHROME - width == view


def test_a_report_is_read_and_a_bad_width_ignored():
    assert layout.parse_fit("/") is None
    assert layout.parse_fit("/?token=abc") is None
    assert layout.parse_fit("/?trfc_fit=n1&width=1600") == ("n1", 1600.0)
    for bad in ("", "abc", "nan", "inf", "-5", "1e9", "150"):
        assert layout.parse_fit(f"/?trfc_fit=n1&width={bad}") == ("n1", None)


def test_the_script_quotes_the_nonce():
    script = layout.fit_script("a'b\"c")
    assert 'encodeURIComponent("a\'b\\"c")' in script
    assert "window.innerWidth" in script


def _report(board, nonce, width):
    """The HTTP status of a window report for `nonce`."""
    url = f"http://127.0.0.1:{board.server.get_port()}/?trfc_fit={nonce}&width={width}"
    with urllib.request.urlopen(url, timeout=10) as response:
        assert response.read() == b""
        return response.status


def test_a_tab_fits_its_panel_once(dashboard, monkeypatch):
    widths = []
    set_width = PanelHandle.set_width

    def record(panel, width):
        widths.append((panel, width))
        set_width(panel, width)

    monkeypatch.setattr(PanelHandle, "set_width", record)
    client = RawClient(_ws(dashboard), _origin(dashboard))
    try:
        session = _session(dashboard, {})
        widths.clear()  # the panel as it opens
        assert _report(dashboard, "not-a-tab", 1600) == 204  # no such tab: nothing set
        assert _report(dashboard, session.fit_nonce, math.nan) == 204  # ignored
        assert widths == []
        port = dashboard.server.get_port()
        url = f"http://127.0.0.1:{port}/?trfc_fit={session.fit_nonce}&width=1600"
        assert _refused(url, Host=f"evil.example:{port}") == 403  # the guard comes first
        assert widths == []
        assert _report(dashboard, session.fit_nonce, 1600) == 204
        _wait(lambda: widths == [(session.charts_panel, 739)])
        assert _report(dashboard, session.fit_nonce, 1280) == 204  # later: the user's panels
        time.sleep(0.5)  # the report is handled on a thread of its own: time to act, if it did
        assert widths == [(session.charts_panel, 739)]
    finally:
        client.close()
    _wait(lambda: session.fit_nonce not in dashboard.fits)  # gone with its tab
