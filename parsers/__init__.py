"""Log files in, canonical signals out.

`parsers.signals` defines the canonical signal names and units of DESIGN.md §5. Readers for
MCAP and CSV logs, channel maps and uniform clocks live here as they are built.
"""
