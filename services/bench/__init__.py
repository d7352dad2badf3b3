"""Benchmarks behind ``agv-nav bench``."""
