"""Arrow keys on the dashboard's panels move the widget they are on, never the 3D camera.

viser's camera controls listen for the arrow keys on the whole document and skip only text
fields (`isFormElement` in viser's CameraControls.tsx): an arrow key on the slider's thumb
moves the selection (Mantine handles it in React's listener on the page's root element) and
then also reaches the document and turns the camera. The script below, run once in each
browser tab, stops arrow keys whose target is an element of the page at `document.body`,
after React has handled them and before they reach the document. Arrow keys with nothing
focused (target `body`, as after a click on the 3D view) still turn the camera.

viser runs a client script only through its `RunJavascriptMessage` (how its own
`add_plotly` loads plotly.js); no public call sends one, hence the private names below.
"""

from __future__ import annotations

import viser
from viser import _messages

ARROW_KEYS = ("ArrowUp", "ArrowDown", "ArrowLeft", "ArrowRight")
"""The keys kept off the camera when a widget has the focus."""

SCRIPT = f"""
if (!window.__trfcArrowKeys) {{
  window.__trfcArrowKeys = true;
  const keys = new Set({list(ARROW_KEYS)!r});
  document.body.addEventListener("keydown", (event) => {{
    const target = event.target;
    if (keys.has(event.code) && target instanceof Element && target !== document.body
        && !(target instanceof HTMLCanvasElement)) {{
      event.stopPropagation();
    }}
  }});
}}
"""
"""Installs the listener once per page (a reconnect runs it again: the flag keeps one)."""


def keep_arrow_keys_off_the_camera(client: viser.ClientHandle) -> None:
    """Run `SCRIPT` in `client`'s browser tab."""
    run_script(client, SCRIPT)


def run_script(client: viser.ClientHandle, source: str) -> None:
    """Run the JavaScript `source` in `client`'s browser tab (see the module's docstring)."""
    client.gui._websock_interface.queue_message(  # noqa: SLF001 - see the module's docstring
        _messages.RunJavascriptMessage(source=source)
    )
