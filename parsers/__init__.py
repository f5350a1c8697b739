"""Log files in, canonical signals out.

`parsers.signals` defines the canonical signal names and units of docs/contracts.md. Readers for
MCAP and CSV logs, channel maps and uniform clocks live here as they are built.
"""
