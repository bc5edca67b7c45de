"""Packaging: one version, compatible ranges in the metadata, the lock file that CI
installs is what is installed, and the files a package ships."""

import re
import tomllib
from importlib import metadata
from pathlib import Path

import pytest

import jaxhex

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))


def test_version_comes_from_the_metadata():
    assert jaxhex.__version__ == metadata.version("jaxhex") == PYPROJECT["project"]["version"]


def test_dependencies_are_ranges_not_pins():
    deps = PYPROJECT["project"]["dependencies"]
    extras = [d for group in PYPROJECT["project"]["optional-dependencies"].values() for d in group]
    for dep in deps + extras:
        assert "==" not in dep, dep
    names = {re.split(r"[<>=!~\[ ;]", d, maxsplit=1)[0].lower() for d in deps}
    assert "jaxlib" not in names  # jax declares it
    assert {"jax", "diffrax", "equinox", "optimistix", "numpy", "matplotlib"} <= names


def _lock():
    pins = {}
    for line in (ROOT / "requirements.lock").read_text(encoding="utf-8").splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, eq, version = line.partition("==")
            assert eq, f"requirements.lock: {line!r} is not an exact pin"
            pins[name.strip().lower().replace("_", "-")] = version.strip()
    return pins


def test_lock_file_pins_the_installed_versions():
    """The environment the tests run in is the locked one (the Makefile installs it)."""
    pins = _lock()
    assert "jaxhex" not in pins and {"jax", "jaxlib", "diffrax", "pytest", "mkdocs"} <= set(pins)
    wrong = {}
    for name, version in pins.items():
        try:
            installed = metadata.version(name)
        except metadata.PackageNotFoundError:
            installed = None
        if installed != version:
            wrong[name] = (version, installed)
    if wrong and not (ROOT / ".venv").exists():
        pytest.skip(f"not the Makefile's environment: {wrong}")
    assert not wrong, f"installed versions differ from requirements.lock: {wrong}"


def test_lock_satisfies_the_declared_ranges():
    from packaging.requirements import Requirement

    pins = _lock()
    groups = PYPROJECT["project"]["optional-dependencies"]
    for spec in PYPROJECT["project"]["dependencies"] + groups["test"] + groups["docs"]:
        req = Requirement(spec)
        name = req.name.lower().replace("_", "-")
        assert name in pins, f"{name} is not in requirements.lock"
        assert req.specifier.contains(pins[name]), (spec, pins[name])


def test_shipped_files():
    package = Path(jaxhex.__file__).parent
    assert (package / "py.typed").is_file()
    assert "MIT License" in (ROOT / "LICENSE").read_text(encoding="utf-8")
    changelog = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    assert "## Unreleased" in changelog and f"## {jaxhex.__version__}" in changelog


def _example_files() -> set[str]:
    """What the package uses at run time, relative to `data/`: the configurations and
    records `jaxhex.example_names()` names, each record with its sidecar."""
    data = jaxhex.data_dir()
    names = jaxhex.example_names()
    paths = [jaxhex.example_config(n) for n in names["configs"]]
    for name in names["records"]:
        csv = jaxhex.example_record(name)
        paths += [csv, csv.with_suffix(".toml")]
    return {p.relative_to(data).as_posix() for p in paths}


def _wheel_data_files() -> set[str]:
    """The files pyproject.toml's force-include puts under `jaxhex/data/` in the wheel
    (a directory entry: every file below it, as hatchling walks it), relative to it."""
    forced = PYPROJECT["tool"]["hatch"]["build"]["targets"]["wheel"]["force-include"]
    out = set()
    for source, target in forced.items():
        assert target == "jaxhex/" + source, (source, target)  # data/ keeps its tree
        path = ROOT / source
        files = [path] if path.is_file() else [p for p in path.rglob("*") if p.is_file()]
        assert files, f"force-include {source}: nothing there"
        out |= {f.relative_to(ROOT / "data").as_posix() for f in files}
    return out


def test_the_wheel_ships_the_example_data_and_nothing_else_of_data():
    """The wheel's data are exactly the files the package names (the robustness
    benchmark's records, test robots and static tests stay in the repository)."""
    shipped = _wheel_data_files()
    assert shipped == _example_files()
    assert not any(p.startswith("records/robustness/") for p in shipped)
    assert (ROOT / "data" / "records" / "robustness").is_dir()  # still in the repository
