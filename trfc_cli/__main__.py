"""`python -m trfc_cli` runs the `trfc` command."""

from trfc_cli.cli import main

main()
