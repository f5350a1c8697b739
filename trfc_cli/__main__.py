"""`python -m trfc` runs the `trfc` command."""

from trfc.cli.app import main

main()
