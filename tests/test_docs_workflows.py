"""The documentation's workflow pages run as written: their Python blocks, in order, in
one namespace per page, in a temporary directory; the library prints nothing to
stderr while they run (it is quiet unless asked)."""

import contextlib
import io
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = ROOT / "docs" / "workflows"
# The pages that solve an identification or a sweep take a minute on two cores.
SLOW = {"identify.md", "sweep.md"}
NEEDS = {"identify.md": "pandas", "simulate.md": "xarray", "sweep.md": "xarray"}


def _blocks(page: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", page.read_text(encoding="utf-8"), flags=re.S)


def test_every_page_has_examples_and_is_in_the_nav():
    pages = sorted(p.name for p in PAGES.glob("*.md"))
    assert {"simulate.md", "identify.md", "sweep.md", "modal.md"} <= set(pages)
    nav = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    for name in pages:
        assert _blocks(PAGES / name), name
        assert f"workflows/{name}" in nav, name


@pytest.mark.parametrize(
    "name",
    [
        pytest.param(p.name, marks=[pytest.mark.slow] if p.name in SLOW else [])
        for p in sorted(PAGES.glob("*.md"))
    ],
)
def test_workflow_page_runs(name, tmp_path, monkeypatch):
    if name in NEEDS:
        pytest.importorskip(NEEDS[name])
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        for i, block in enumerate(_blocks(PAGES / name)):
            exec(compile(block, f"docs/workflows/{name} block {i + 1}", "exec"), namespace)
    assert err.getvalue() == "", err.getvalue()
