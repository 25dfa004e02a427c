"""Benchmarks behind ``codesign bench``: each measures a baseline in the same run."""
