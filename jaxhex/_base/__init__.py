"""The foundation every layer may use; it imports nothing else of jaxhex.

`_errors` (the error types a user's input can cause), `_validation` (the rules every
user-given value passes), `_compile` (`jit`, the one way jaxhex compiles a program),
`_runtime` (process-wide JAX settings applied at import), `_distributed` (batches over
devices and processes), `_version` (the installed version).

This `__init__` imports nothing: `jaxhex/__init__.py` applies `_runtime` before JAX
starts, and x64 before any module creates an array.
"""
