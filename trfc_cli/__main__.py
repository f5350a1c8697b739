"""`python -m trfc` runs the `trfc` command (Ctrl-C handling first: `trfc.cli.entry`)."""

from trfc.cli.entry import main

main()
