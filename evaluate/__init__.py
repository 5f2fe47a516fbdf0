"""Comparison, benchmarks and figures."""
