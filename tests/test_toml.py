"""TOML line positions: linear time on long lines."""

import time

from jaxhex._data._toml import TomlLines


def test_header_scan_is_linear_on_long_lines():
    # The former header pattern backtracked polynomially on "[" + spaces + "x" (measured:
    # 0.4 s for "[a" + 5000 spaces + "x", 503 s for "[" + 5000 spaces + "x").
    for line in ("[" + " " * 40_000 + "x", "[a" + " " * 40_000 + "x", "[a" + " " * 40_000 + "b]x"):
        start = time.perf_counter()
        TomlLines(line + "\n")
        assert time.perf_counter() - start < 0.5
    text = '[b]\nc = 1\n[[d . e]]  # note\nf = 2\n["q' + " " * 40_000 + 'r"]\ng = 3\n'
    start = time.perf_counter()
    lines = TomlLines(text)
    assert time.perf_counter() - start < 0.5
    assert lines.find(("b", None), "c") == 2
    assert lines.find(("d.e", 0), "f") == 4
    assert lines.find(("b", None)) == 1
    assert lines.find(('"q' + " " * 40_000 + 'r"', None), "g") == 6
