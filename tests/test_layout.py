"""The package's layout rules, checked on the source: private modules are used only by
jaxhex itself and by their own tests, scripts import each other as modules, modules stay
small, and no code asks a rod model which variant it is by name."""

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# A test may import the private module it tests (test_sweep.py ↔ jaxhex/_sweep.py),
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
    "test_damper.py": {"_damper"},
    # the reach test at an estimate: its problem, residuals and Gauss–Newton errors
    "test_reach.py": {"_reach", "_least_squares", "_problem", "_starts"},
    "test_stop.py": {"_stop"},
    "test_sweep.py": {"_sweep", "_members", "_discrete"},  # the exact path's input plan
    "test_commands.py": {"_commands"},
    "test_validation.py": {"_validation"},
    "test_toml.py": {"_toml"},
    "test_design.py": {"_design", "_design_check"},  # the design and its Monte Carlo check
    # The multi-process worker of test_distributed.py: the batch split (_distributed) of
    # the batched Levenberg–Marquardt solve (_least_squares).
    "_distributed_worker.py": {"_distributed", "_least_squares"},
}
MAX_LINES = 500  # one algorithm may need more: _discrete.py (the exact discretisation)
LONG_ALLOWED = {"_discrete.py"}


def _private_imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            parts = node.module.split(".")
            if parts[0] == "jaxhex" and len(parts) > 1 and parts[1].startswith("_"):
                found.add(parts[1])
        elif isinstance(node, ast.Import):
            for alias in node.names:
                parts = alias.name.split(".")
                if parts[0] == "jaxhex" and len(parts) > 1 and parts[1].startswith("_"):
                    found.add(parts[1])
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
    sizes = {p.name: len(p.read_text().splitlines()) for p in (ROOT / "jaxhex").glob("*.py")}
    long = {n: s for n, s in sizes.items() if s > MAX_LINES and n not in LONG_ALLOWED}
    assert not long, long


def test_no_string_dispatch_on_the_rod_variant():
    # The rod model is an object: code calls its methods, it never compares its name.
    pattern = re.compile(r"variant(\.name)?\s*[!=]=|[!=]=\s*\S*variant\b")
    hits = []
    for p in (ROOT / "jaxhex").glob("*.py"):
        for k, line in enumerate(p.read_text().splitlines(), start=1):
            if pattern.search(line):
                hits.append(f"{p.name}:{k}: {line.strip()}")
    assert not hits, hits
