"""Command-line interface (the only place that reads argv)."""
