"""The package's layout rules, checked on the source: private modules are used only by
jaxhex itself and by their own tests, scripts import each other as modules, modules and
functions stay small, and no code asks a rod model which variant it is by name."""

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# A test may import the private module it tests (test_sweep.py ↔ jaxhex/_sweeps/_sweep.py),
# and these the modules listed (tests of more than one module).
OWN = {
    "test_rod_transfer.py": {"_rod", "_printed"},  # W1 identity and the printed variant
    "test_rigid_body.py": {"_platform"},
    "test_fuzzy_primitives.py": {"_fuzzy"},
    "test_static_test.py": {"_static_test"},
    "test_static_correction.py": {"_static_correction"},
    "test_least_squares.py": {"_least_squares"},
    "test_problem.py": {"_problem", "_least_squares"},  # the residuals' Jacobian
    "test_assessment.py": {"_assessment", "_least_squares"},  # warnings on an uncertainty
    # the assessment's combinations and outcome on a stand-in problem, the confirmation
    "test_combinations.py": {"_assessment", "_least_squares", "_multistart", "_outcome"},
    "test_multistart.py": {"_least_squares"},  # a FitState to judge
    "test_window_box.py": {"_assessment", "_least_squares", "_problem", "_starts"},
    "test_damper.py": {"_damper"},
    # the reach test at an estimate: its problem, residuals and Gauss–Newton errors
    "test_reach.py": {"_reach", "_least_squares", "_problem", "_starts"},
    "test_stop.py": {"_stop"},
    "test_sweep.py": {"_sweep", "_members", "_discrete"},  # the exact path's input plan
    "test_commands.py": {"_commands"},
    "test_validation.py": {"_validation"},
    "test_toml.py": {"_toml"},
    "test_design.py": {"_design", "_design_check"},  # the design and its Monte Carlo check
    "test_state_space.py": {
        "_state_space",
        "_rod",
    },  # the rod modes' normalisation  # the design and its Monte Carlo check
    # The multi-process worker of test_distributed.py: the batch split (_distributed) of
    # the batched Levenberg–Marquardt solve (_least_squares).
    "_distributed_worker.py": {"_distributed", "_least_squares"},
}
MAX_LINES = 500  # one algorithm may need more: _discrete.py (the exact discretisation)
LONG_ALLOWED = {"_discrete.py"}
MAX_FUNCTION_LINES = 120  # a function's lines, `def` to its last (decorators excluded)


def _is_module(dotted: str) -> bool:
    path = ROOT.joinpath(*dotted.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def _private_imports(path: Path) -> set[str]:
    """The private modules of jaxhex that `path` imports, by their own names (`_sweep`
    for `jaxhex._sweeps._sweep`), or a private package if it imports one as a whole."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found = set()

    def add(dotted: str) -> None:
        parts = dotted.split(".")
        private = [p for p in parts[1:] if p.startswith("_") and not p.startswith("__")]
        if parts[0] == "jaxhex" and private:
            found.add(private[-1])

    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            modules = [a.name for a in node.names if _is_module(f"{node.module}.{a.name}")]
            for name in modules:
                add(f"{node.module}.{name}")
            if not modules:
                add(node.module)
        elif isinstance(node, ast.Import):
            for alias in node.names:
                add(alias.name)
        elif isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
            dunder = node.attr.startswith("__") and node.attr.endswith("__")  # __version__
            if node.value.id == "jaxhex" and node.attr.startswith("_") and not dunder:
                found.add(node.attr)
    return found


def test_scripts_use_only_public_names():
    bad = {}
    for path in sorted((ROOT / "experiments").rglob("*.py")):
        names = _private_imports(path)
        if names:
            bad[str(path.relative_to(ROOT))] = sorted(names)
    assert not bad, bad


def test_tests_import_only_their_own_private_module():
    bad = {}
    for path in sorted((ROOT / "tests").glob("*.py")):
        own = OWN.get(path.name, set()) | {"_" + path.stem.removeprefix("test_")}
        names = _private_imports(path) - own
        if names:
            bad[path.name] = sorted(names)
    assert not bad, bad


def test_no_path_imports_or_sys_path_edits():
    pattern = re.compile(r"sys\.path\.(insert|append)|spec_from_file_location")
    hits = [
        str(p.relative_to(ROOT))
        for p in list((ROOT / "experiments").rglob("*.py")) + list((ROOT / "tests").glob("*.py"))
        if p.name != "test_layout.py" and pattern.search(p.read_text(encoding="utf-8"))
    ]
    assert not hits, hits


def test_modules_stay_small():
    sizes = {p.name: len(p.read_text().splitlines()) for p in (ROOT / "jaxhex").rglob("*.py")}
    long = {n: s for n, s in sizes.items() if s > MAX_LINES and n not in LONG_ALLOWED}
    assert not long, long


def test_functions_stay_short():
    # Every function, method and nested function: a longer one is split into named steps.
    long = []
    for path in sorted((ROOT / "jaxhex").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                length = node.end_lineno - node.lineno + 1
                if length > MAX_FUNCTION_LINES:
                    long.append(f"{path.relative_to(ROOT)}:{node.name} {length}")
    assert not long, long


def test_no_string_dispatch_on_the_rod_variant():
    # The rod model is an object: code calls its methods, it never compares its name.
    pattern = re.compile(r"variant(\.name)?\s*[!=]=|[!=]=\s*\S*variant\b")
    hits = []
    for p in (ROOT / "jaxhex").rglob("*.py"):
        for k, line in enumerate(p.read_text().splitlines(), start=1):
            if pattern.search(line):
                hits.append(f"{p.name}:{k}: {line.strip()}")
    assert not hits, hits


# The layers, bottom up. A module may import its own layer and the layers below; the
# two application layers of rank 4 do not import each other. The public API
# (`jaxhex/__init__.py`) re-exports the layers below it; the command line's modules
# (`_cli`) are its clients, and `jaxhex.cli` with `jaxhex.__main__` the top.
LAYERS = {
    "_base": 0,
    "_physics": 1,
    "_solution": 2,
    "_data": 3,
    "_identification": 4,
    "_sweeps": 4,
    "_cli": 6,
}
API_RANK = 5
TOP_RANK = 7


def _module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def module_imports(sources: dict[str, str], packages: set[str]) -> dict[str, set[str]]:
    """Every import of a jaxhex module by another, deferred ones included.

    `sources` maps a dotted module name to its source; `packages` names the modules
    that are packages (an `__init__.py`). A `from X import name` counts as an import of
    `X.name` where that is a module, else of `X`."""
    known = set(sources)
    edges: dict[str, set[str]] = {name: set() for name in sources}
    for name, text in sources.items():
        package = name if name in packages else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")
                    base = base[: len(base) - (node.level - 1)]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                if not target.startswith("jaxhex"):
                    continue
                subs = [f"{target}.{a.name}" for a in node.names]
                modules = [s for s in subs if s in known]
                edges[name].update(modules or ([target] if target in known else []))
            elif isinstance(node, ast.Import):
                edges[name].update(a.name for a in node.names if a.name in known)
        edges[name].discard(name)
    return edges


def rank(module: str) -> tuple[int, str]:
    """A module's layer: its rank and the layer's name."""
    parts = module.split(".")
    if len(parts) > 1 and parts[1] in LAYERS:
        return LAYERS[parts[1]], parts[1]
    if module == "jaxhex":
        return API_RANK, "jaxhex"
    return TOP_RANK, "top"


def layer_violations(edges: dict[str, set[str]]) -> list[str]:
    """Imports that run up the layers or across the two application layers."""
    bad = []
    for source, targets in sorted(edges.items()):
        (r_s, l_s) = rank(source)
        for target in sorted(targets):
            (r_t, l_t) = rank(target)
            if r_t > r_s or (r_t == r_s and l_t != l_s):
                bad.append(f"{source} imports {target} ({l_s} -> {l_t})")
    return bad


def import_cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The import loops (strongly connected components of more than one module)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return cycles


def _package_sources() -> tuple[dict[str, str], set[str]]:
    root = ROOT / "jaxhex"
    files = sorted(root.rglob("*.py"))
    sources = {_module_name(p, root): p.read_text(encoding="utf-8") for p in files}
    packages = {_module_name(p, root) for p in files if p.name == "__init__.py"}
    return sources, packages


def test_every_module_lives_in_a_layer():
    sources, _ = _package_sources()
    stray = [m for m in sources if m.count(".") > 1 and m.split(".")[1] not in LAYERS]
    top = {m for m in sources if m.count(".") <= 1 and m.partition(".")[2] not in LAYERS}
    assert not stray, stray
    assert top == {"jaxhex", "jaxhex.cli", "jaxhex.__main__"}, top


def test_imports_run_down_the_layers_without_loops():
    sources, packages = _package_sources()
    edges = module_imports(sources, packages)
    assert sum(len(t) for t in edges.values()) > 200  # the parser sees the imports
    assert not layer_violations(edges)
    assert not import_cycles(edges)


def test_the_layer_check_fails_on_an_upward_import_and_a_loop():
    sources, packages = _package_sources()
    # One deferred import added that runs up from the physics core to identification.
    upward = dict(sources)
    upward["jaxhex._physics._geometry"] += (
        "\n\ndef _late():\n    from .._identification._problem import make_problem\n"
    )
    assert layer_violations(module_imports(upward, packages)) == [
        "jaxhex._physics._geometry imports jaxhex._identification._problem "
        "(_physics -> _identification)"
    ]
    # One import that closes a loop inside a layer (geometry imports rotation).
    loop = dict(sources)
    loop["jaxhex._physics._rotation"] += "\nfrom . import _geometry\n"
    edges = module_imports(loop, packages)
    assert not layer_violations(edges)
    assert import_cycles(edges) == [["jaxhex._physics._geometry", "jaxhex._physics._rotation"]]
    # A module of one application layer importing the other is refused too.
    across = dict(sources)
    across["jaxhex._sweeps._sweep"] += "\nfrom .._identification import _problem\n"
    assert layer_violations(module_imports(across, packages)) == [
        "jaxhex._sweeps._sweep imports jaxhex._identification._problem (_sweeps -> _identification)"
    ]


def test_architecture_names_every_module_once_under_its_folder():
    # docs/architecture.md: a `### `_folder/`` heading per package and a "- `_name` —"
    # item per module beneath it; the tree and the page must list the same modules.
    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    named: list[str] = []
    folder = None
    for line in text.splitlines():
        heading = re.match(r"### `(_[a-z_/]+)/`$", line)
        if heading:
            folder = heading.group(1)
        elif line.startswith("## "):
            folder = None
        item = re.match(r"- `(_[a-z_0-9]+)` —", line)
        if item and folder:
            named.append(f"{folder}/{item.group(1)}")
    root = ROOT / "jaxhex"
    files = sorted(
        str(p.relative_to(root).with_suffix(""))
        for p in root.rglob("_*.py")
        if p.name != "__init__.py" and p.parent != root
    )
    assert len(named) == len(set(named)), sorted(n for n in named if named.count(n) > 1)
    assert sorted(named) == files
