"""Results out to files people open (CSV, Parquet, JSON, HTML with figures), and back.

`results` owns the analysis folder (writes the set, reads it back), `summary` types
summary.json, `columns` documents the results columns, `spectra` the per-window spectra;
`html` and `calibration_html` render the reports (the reports extra: plotly).
"""
