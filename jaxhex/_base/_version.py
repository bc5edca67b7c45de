"""The installed version of jaxhex, read once from the package metadata."""

from importlib.metadata import PackageNotFoundError, version


def _version() -> str:
    try:
        return version("jaxhex")
    except PackageNotFoundError:  # imported from a source tree that was never installed
        return "0+unknown"


__version__ = _version()
"""The installed version, from the package metadata (set in `pyproject.toml`)."""
