"""Every public name of `jaxhex` has an entry (`::: jaxhex.NAME`) in the API pages, and
every entry names a public name."""

import re
import types
from pathlib import Path

import jaxhex

API = Path(__file__).resolve().parents[1] / "docs" / "api"


def _entries() -> set[str]:
    names = set()
    for page in API.glob("*.md"):
        names |= set(re.findall(r"^::: jaxhex\.(\w+)\s*$", page.read_text("utf-8"), re.M))
    return names


def test_every_public_name_has_an_api_entry():
    public = {
        n
        for n in dir(jaxhex)
        if not n.startswith("_") and not isinstance(getattr(jaxhex, n), types.ModuleType)
    }
    entries = _entries()
    assert len(public) > 150  # the check sees the real namespace
    assert sorted(public - entries) == [], "public names without an API entry"
    assert sorted(entries - public) == [], "API entries of names jaxhex does not export"
