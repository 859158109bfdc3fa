"""Self-contained HTML reports and the papers' reproduction tables."""
