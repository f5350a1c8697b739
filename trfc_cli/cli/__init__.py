"""The `trfc` command: a thin typer layer over the library, its progress bars and the demo."""
