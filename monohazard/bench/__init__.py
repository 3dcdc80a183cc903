"""Benchmark: scoring hazard maps against rendered ground truth, and the suite runner."""
