"""Seeded, reproducible fuzzing of the log readers (issue 12): only data or a TrfcError.

`python -m tests.fuzz --count 100000` (or `make fuzz`) runs the long campaign; `test_fuzz.py`
runs a short one in `make test`. Formats are pluggable (`formats.register`).
"""
