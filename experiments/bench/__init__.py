"""Benchmarks of jaxhex against SciPy and against its own paths."""
