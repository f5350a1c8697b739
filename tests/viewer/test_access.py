"""Who may use the dashboard, and what a hostile client's values do (nothing to others)."""

# ruff: noqa: S310, S104, S106 - local http URLs, a bind to all interfaces and a token are the subject

import math
import socket
import threading
import time
import urllib.error
import urllib.request

import msgspec
import pytest
import viser
import websockets.exceptions
from trfc.viewer.access import Access, is_loopback
from trfc.viewer.dashboard import Dashboard
from websockets.datastructures import Headers
from websockets.http11 import Request
from websockets.sync.client import connect

from tests.viewer.conftest import free_port

PROTOCOL = f"viser-v{viser.__version__}"


class RawClient:
    """A websocket client that reads everything the server sends, on a thread."""

    def __init__(self, url, origin, **options):
        self.ws = connect(url, origin=origin, subprotocols=[PROTOCOL], max_size=None, **options)
        self.received = 0
        self.closed = None
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()
        # viser counts a client as connected once it reports its camera, as browsers do
        camera = {
            "type": "ViewerCameraMessage", "wxyz": (1.0, 0.0, 0.0, 0.0), "position": (0.0, -10.0, 5.0),
            "fov": 1.0, "near": 0.01, "far": 1000.0, "image_height": 600, "image_width": 800,
            "look_at": (0.0, 0.0, 0.0), "up_direction": (0.0, 0.0, 1.0),
        }  # fmt: skip
        self.ws.send(msgspec.msgpack.encode(camera))

    def _read(self):
        try:
            while True:
                self.received += len(self.ws.recv())
        except websockets.exceptions.ConnectionClosed as err:
            self.closed = err.rcvd.code if err.rcvd else -1

    def send(self, uuid, value):
        message = {"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": value}}
        self.ws.send(msgspec.msgpack.encode(message))

    def close(self):
        self.ws.close()
        self.thread.join(5)


def _ws(board):
    return board.url.replace("http://", "ws://").split("/?")[0]


def _origin(board):
    return f"http://127.0.0.1:{board.server.get_port()}"


def _refused(url, **headers):
    """The HTTP status of a refused GET (the error's response closed)."""
    request = urllib.request.Request(url, headers=headers)
    with pytest.raises(urllib.error.HTTPError) as err:
        urllib.request.urlopen(request, timeout=10)
    err.value.close()
    return err.value.code


def _wait(predicate, timeout=20.0):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)


def _session(board, before):
    _wait(lambda: len(board.sessions) > len(before))
    (new,) = set(board.sessions) - set(before)
    session = board.sessions[new]
    _wait(lambda: session.window_text.content != "")
    return session


def test_a_websocket_from_another_origin_is_refused(dashboard):
    with pytest.raises(websockets.exceptions.InvalidStatus) as err:
        connect(_ws(dashboard), origin="http://evil.example", subprotocols=[PROTOCOL])
    assert err.value.response.status_code == 403
    assert b"another origin" in err.value.response.body
    assert dashboard.sessions == {}
    client = RawClient(_ws(dashboard), _origin(dashboard))  # the dashboard's own page is let in
    try:
        _session(dashboard, {})
    finally:
        client.close()


def test_a_rebound_host_name_is_refused(dashboard):
    # a page of evil.example whose DNS now points at 127.0.0.1: same origin, foreign Host
    port = dashboard.server.get_port()
    with (
        socket.create_connection(("127.0.0.1", port)) as sock,
        pytest.raises(websockets.exceptions.InvalidStatus) as err,
    ):
        connect(
            f"ws://evil.example:{port}",
            sock=sock,
            origin=f"http://evil.example:{port}",
            subprotocols=[PROTOCOL],
        )
    assert err.value.response.status_code == 403
    assert b"not this machine's loopback" in err.value.response.body
    assert _refused(dashboard.url, Host=f"evil.example:{port}") == 403


def test_off_loopback_a_token_is_required(demo):
    assert not is_loopback("0.0.0.0") and is_loopback("127.0.0.1") and is_loopback("::1")
    board = Dashboard(demo.folder / "paper", host="127.0.0.1", port=free_port(), token="s3cret")
    try:
        base = board.url.split("/?")[0]
        assert board.url == f"{base}/?token=s3cret"
        assert _refused(base) == 403
        assert _refused(f"{base}/?token=wrong") == 403
        with urllib.request.urlopen(board.url, timeout=10) as page:
            assert page.status == 200
            cookie = page.headers["Set-Cookie"]
        assert cookie.startswith("trfc_token=s3cret;") and "HttpOnly" in cookie
        with pytest.raises(websockets.exceptions.InvalidStatus):
            connect(_ws(board), origin=_origin(board), subprotocols=[PROTOCOL])
        client = RawClient(
            _ws(board), _origin(board), additional_headers={"Cookie": "trfc_token=s3cret"}
        )
        try:
            _session(board, {})
        finally:
            client.close()
    finally:
        board.stop()


def test_a_non_loopback_bind_gets_a_token_by_itself(demo):
    board = Dashboard(demo.folder / "paper", host="0.0.0.0", port=free_port())
    try:
        assert board.token is not None and len(board.token) >= 32
        assert board.url.endswith(f"/?token={board.token}")
        port = board.server.get_port()
        assert _refused(f"http://127.0.0.1:{port}/") == 403  # even from this machine
        with urllib.request.urlopen(
            f"http://127.0.0.1:{port}/?token={board.token}", timeout=10
        ) as page:
            assert page.status == 200
    finally:
        board.stop()


def test_two_host_headers_are_refused():
    headers = Headers([("Host", "127.0.0.1:1"), ("Host", "evil.example")])
    assert "exactly one Host" in Access().refusal(Request("/", headers))
    assert Access().refusal(Request("/", Headers([("Host", "localhost:8080")]))) is None


def test_hostile_values_reach_no_other_client(dashboard):
    n = len(dashboard.results.table)
    bystander = RawClient(_ws(dashboard), _origin(dashboard))
    other = _session(dashboard, {})
    other_index = other.index
    attacker = RawClient(_ws(dashboard), _origin(dashboard))
    session = _session(dashboard, {**dashboard.sessions})
    slider = session.slider._impl.uuid
    try:
        for value, expected in ((1399, n - 1), (-399, 0), (1.5e300, n - 1), (7, 6)):
            attacker.send(slider, value)
            _wait(lambda e=expected: session.index == e and session.slider.value == e + 1)
        for junk in (math.nan, "abc", None, [1, 2], {"x": 1}):
            attacker.send(slider, junk)
        time.sleep(0.5)
        assert session.index == 6  # not a number: the window stays
        attacker.send(session.compare_choice._impl.uuid, "/etc")
        _wait(lambda: "not offered" in session.compare_text.content)
        assert session.compare is None or session.compare.folder != "/etc"
        # the others saw none of it, and the server still serves new clients
        assert other.index == other_index and bystander.closed is None
        late = RawClient(_ws(dashboard), _origin(dashboard))
        try:
            fresh = _session(dashboard, {**dashboard.sessions})
            assert fresh.index == n // 2
            _wait(lambda: late.received > 10_000)
            assert late.closed is None and attacker.closed is None
        finally:
            late.close()
    finally:
        attacker.close()
        bystander.close()


def test_each_client_has_its_own_selection(dashboard):
    a = RawClient(_ws(dashboard), _origin(dashboard))
    first = _session(dashboard, {})
    b = RawClient(_ws(dashboard), _origin(dashboard))
    second = _session(dashboard, {**dashboard.sessions})
    try:
        first.select(10)
        assert first.index == 9
        assert second.index == len(dashboard.results.table) // 2
        second.select(20)
        assert first.index == 9 and second.index == 19
    finally:
        a.close()
        b.close()
    _wait(lambda: dashboard.sessions == {})
