"""The studies of jaxhex: the papers' results, benchmarks, record generators.

Run a study as a module from the repository root, e.g.
`python -m experiments.paper000_impulse --quick`.
"""
