"""The charts panel's width for the browser window it is shown in.

The 3D view keeps about a third of the window (`VIEW_SHARE`); the charts panel takes the
rest beside the control panel, never narrower than its width at 1280 x 800 and at most
`WIDEST_CHARTS`. At 1280 x 800 that is the fixed layout of before (320 + 540 px panels, a
412 px view); at 1600 x 1000 the charts widen from 540 to 739 px and the view narrows from
732 to 533 px.

Why: the browser may draw the 3D view in software (SwiftShader), and a click on the view
waits behind one WebGL frame (viser's camera controls ask for one on every pointer down
and up on the view), whose cost grows with the view's pixels. With a fixed layout the view
took 46 % of a 1600 px window; the charts, which are read more closely, gain the width.

viser sets panel widths in CSS pixels and tells the server the 3D view's size only in
device pixels (its camera's `canvas.width`), not the device pixel ratio (2 on many
laptops) nor the window. So each browser tab runs `fit_script` once, when it connects: it
asks the dashboard's own server for ``?trfc_fit=<nonce>&width=<window.innerWidth>`` (a
request like any other, through `trfc.viewer.access`), and the session with that nonce
sets its panel (`parse_fit`). Only once: after that the panels are the user's to resize.
"""

from __future__ import annotations

import json
import math
from urllib.parse import parse_qs, urlsplit

VIEW_SHARE = 1 / 3
"""Share of the window's width left to the 3D view [1]."""
WIDEST_CHARTS = 800
"""Widest charts panel [px] (on a wide screen the rest goes to the 3D view)."""
DOCK_CHROME = 8
"""Width of the dividers between the docked panels and the 3D view [CSS px]."""
FIT = "trfc_fit"
"""The query parameter of a window report (its value is the tab's nonce)."""
WINDOW_RANGE = (200.0, 20000.0)
"""Window widths believed [CSS px]; a report outside them is ignored."""


def charts_width(window: float, main: int, narrowest: int) -> int:
    """The charts panel's width in a window `window` CSS px wide (pure).

    `main` is the control panel's width and `narrowest` the charts panel's least width.
    """
    rest = window - main - DOCK_CHROME - VIEW_SHARE * window
    return round(min(WIDEST_CHARTS, max(narrowest, rest)))


def fit_script(nonce: str) -> str:
    """The script a tab runs once: report its window's width with its `nonce`."""
    return (
        "fetch(location.pathname + '?" + FIT + "=' + encodeURIComponent("
        + json.dumps(nonce)
        + ") + '&width=' + window.innerWidth, {cache: 'no-store'}).catch(() => {});"
    )  # fmt: skip


def parse_fit(path: str) -> tuple[str, float | None] | None:
    """The nonce and window width [CSS px] a request path reports; None if it is no report.

    The width is None when it is not a number within `WINDOW_RANGE` (the report is then
    answered and ignored).
    """
    query = parse_qs(urlsplit(path).query)
    if FIT not in query:
        return None
    nonce, width = query[FIT][0], query.get("width", [""])[0]
    try:
        value = float(width)
    except ValueError:
        return nonce, None
    if not math.isfinite(value) or not WINDOW_RANGE[0] <= value <= WINDOW_RANGE[1]:
        return nonce, None
    return nonce, value
