"""What each results column holds, with its unit: written into summary.json's ``columns``.

The README's column table documents the same names; tests/reports/test_columns.py checks
that every column a results table can have is documented in both.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from trfc.defaults import ESTIMATES, METHODS, SUBSYSTEMS

if TYPE_CHECKING:
    import pandas as pd

_PER_SUBSYSTEM = {
    "f0_{stem}_hz": "{name} natural frequency, main method [Hz]",
    "f0_{stem}_std_hz": "standard uncertainty of f0_{stem}_hz [Hz]",
    "zeta_{stem}": "{name} damping ratio [1]",
    "flags_{stem}": "why f0_{stem}_hz is empty: flag names joined by |",
}
_PER_ESTIMATE = {
    "mu_{estimate}": "{estimate} μ from the {name} natural frequency [1]",
    "mu_{estimate}_std": "standard uncertainty of mu_{estimate} [1]",
    "flags_{estimate}": "why mu_{estimate} is empty: flag names joined by |",
}
_OTHERS = {
    "time_s": "estimate time: end of its window [s]",
    "mu_fused": "fused μ by the fusion chosen [1]",
    "mu_fused_std": "standard uncertainty of mu_fused (adaptive fusion; empty for eq. 26) [1]",
    "fusion": "what mu_fused was made of: both, after_step, lateral_only, longitudinal_only, none",
    "mu_fused_paper": "fused μ by eq. 26 [1]",
    "mu_fused_adaptive": "fused μ by the adaptive fusion [1]",
    "mu_ref": "the log's reference friction at the estimate time [1]",
}


def column_docs() -> dict[str, str]:
    """Every column a results table can have, with what it holds."""
    docs = {"time_s": _OTHERS["time_s"]}
    for name, stem in SUBSYSTEMS.items():
        docs |= {
            k.format(stem=stem): v.format(stem=stem, name=name) for k, v in _PER_SUBSYSTEM.items()
        }
        for method in METHODS:
            docs[f"f0_{stem}_{method}_hz"] = f"{name} natural frequency by the {method} method [Hz]"
    for name, estimate in ESTIMATES.items():
        docs |= {
            k.format(estimate=estimate): v.format(estimate=estimate, name=name)
            for k, v in _PER_ESTIMATE.items()
        }
    return docs | _OTHERS


def column_doc(column: str) -> str:
    """What the results column `column` holds ("" for a column trfc does not write)."""
    return column_docs().get(column, "")


REFITTED = "used for μ (refitted after steps)"
"""Legend of the f0 track μ came from, where it is none of the methods' sliding windows."""


def refitted_track(table: pd.DataFrame, stem: str) -> bool:
    """Whether ``f0_<stem>_hz`` differs from every method's own column.

    It does when the lateral fit restarted after detected steps: μ then came from a track
    the methods' lines do not show.
    """
    main = table.get(f"f0_{stem}_hz")
    if main is None:
        return False
    methods = [c for c in table.columns if c.startswith(f"f0_{stem}_") and c.endswith("_hz")]
    methods = [c for c in methods if c not in (f"f0_{stem}_hz", f"f0_{stem}_std_hz")]
    return not any(main.equals(table[c]) for c in methods)
