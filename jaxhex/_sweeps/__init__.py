"""Fuzzy-parameter sweeps: the members and their chunked, resumable evaluation
(`_members`) and the α-cut methods (`_sweep`). Imports every layer below the command
line except `_identification`.
"""
