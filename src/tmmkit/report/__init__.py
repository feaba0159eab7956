"""Human-readable output: terminal tables, plots, reports."""
