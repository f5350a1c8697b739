"""The whole chain on one log: read, identify, estimate μ (analyze), fit a calibration, inspect."""
