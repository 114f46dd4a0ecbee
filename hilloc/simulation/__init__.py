"""Simulated worlds for tests, benchmarks and ``hilloc simulate``: truth and bounded noise."""
