"""Results into the viser dashboard in a browser."""
