"""Benchmarks and build scripts; run them as `python -m tools.NAME`."""
