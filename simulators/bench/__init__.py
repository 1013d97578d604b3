"""Benchmarks on the digital twin: accuracy against the truth and speed, printed as tables or JSON."""
