"""Write a calibration as the JSON file `trfc analyze --calibration` reads."""

from __future__ import annotations

import json
from pathlib import Path

from trfc.atomic import atomic_path
from trfc.friction.calibration import Calibration, to_json


def write_calibration(calibration: Calibration, path: Path | str, *, force: bool = False) -> Path:
    """Write `calibration` to `path` atomically; an existing file is kept unless `force`.

    Raises:
        OutputExistsError: `path` exists and `force` is false.
    """
    path = Path(path)
    with atomic_path(path, force=force) as tmp:
        tmp.write_text(json.dumps(to_json(calibration), indent=2) + "\n", encoding="utf-8")
    return path
