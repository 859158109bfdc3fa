"""Results as files: branches (CSV/Parquet)."""
