"""Results out to files people open (CSV, Parquet, JSON, HTML with figures)."""
