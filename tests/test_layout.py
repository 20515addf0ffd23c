"""The house's rules, checked on its source: no import cycle (imports inside functions
counted), lower parts never import higher ones, an optional extra imported only where it is
used, every module with a docstring, and the tests laid out as the package is."""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import nftsmc_pin as nf

PACKAGE = Path(nf.__file__).resolve().parent
TESTS = Path(__file__).resolve().parent

#: The parts from the lowest; a module may import its own part and the parts before it.
LAYERS = (
    ("nftsmc_pin.exceptions", "nftsmc_pin._moved"),
    ("nftsmc_pin.checks", "nftsmc_pin.processes", "nftsmc_pin.files", "nftsmc_pin.csv_tables"),
    ("nftsmc_pin.model",),
    ("nftsmc_pin.controllers",),
    ("nftsmc_pin.sim", "nftsmc_pin.paper", "nftsmc_pin.reproduction"),
    ("nftsmc_pin.mujoco",),
    ("nftsmc_pin.study",),
    ("nftsmc_pin.identification",),
    ("nftsmc_pin.robust",),
    ("nftsmc_pin.robot",),
    ("nftsmc_pin.viz",),
    ("nftsmc_pin.cli",),
)

#: Optional extras: which part may import them (at the place they are used).
EXTRAS = {"mujoco": "nftsmc_pin.mujoco", "meshcat": "nftsmc_pin.viz", "dask": "nftsmc_pin.study",
          "distributed": "nftsmc_pin.study", "pandas": "nftsmc_pin.sim.result"}


def modules() -> dict[str, tuple[Path, bool]]:
    found = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        is_package = parts[-1] == "__init__"
        found[".".join(parts[:-1] if is_package else parts)] = (path, is_package)
    return found


MODULES = modules()


def imports(name: str) -> list[tuple[str, ast.AST]]:
    """The package's modules ``name`` imports (anywhere in it), with the import node."""
    path, is_package = MODULES[name]
    base = name.split(".") if is_package else name.split(".")[:-1]
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        targets = []
        if isinstance(node, ast.ImportFrom):
            if node.level:
                up = base[:len(base) - node.level + 1]
                target = ".".join(up + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            targets = [f"{target}.{alias.name}" for alias in node.names] + [target]
        elif isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        for target in targets:
            while target and target not in MODULES:
                target = target.rpartition(".")[0]
            if target and target != name and not name.startswith(target + "."):
                found.append((target, node))
                break
    return found


@functools.cache
def graph() -> dict[str, set[str]]:
    return {name: {target for target, _ in imports(name)} for name in MODULES}


def layer(name: str) -> int:
    for index, prefixes in enumerate(LAYERS):
        if any(name == p or name.startswith(p + ".") for p in prefixes):
            return index
    return len(LAYERS)  # the face, above everything


def test_there_is_no_import_cycle():
    edges, state, cycles = graph(), {}, []

    def visit(name, path):
        state[name] = "open"
        for target in edges[name]:
            if state.get(target) == "open":
                cycles.append([*path[path.index(target):], target])
            elif target not in state:
                visit(target, [*path, target])
        state[name] = "done"

    for name in MODULES:
        if name not in state:
            visit(name, [name])
    assert not cycles, cycles


def test_lower_parts_never_import_higher_ones():
    wrong = [f"{name} imports {target}" for name in MODULES if name != "nftsmc_pin"
             for target in graph()[name] if target != "nftsmc_pin" and layer(target) > layer(name)]
    assert not wrong, wrong


def test_optional_extras_are_imported_where_they_are_used():
    for name, (path, _) in MODULES.items():
        tree = ast.parse(path.read_text())
        top = {id(node) for node in tree.body}
        for node in ast.walk(tree):
            if not isinstance(node, ast.Import | ast.ImportFrom):
                continue
            roots = ([a.name.split(".")[0] for a in node.names] if isinstance(node, ast.Import)
                     else [(node.module or "").split(".")[0]] if not node.level else [])
            for root in roots:
                if root in EXTRAS:
                    assert name.startswith(EXTRAS[root]), (name, root)
                    assert id(node) not in top, f"{name} imports {root} at its top"


def test_every_module_says_what_it_is():
    for name, (path, _) in MODULES.items():
        assert ast.get_docstring(ast.parse(path.read_text())), name


#: Test modules of a part that are about several of its modules (or a property of all).
CROSS_CUTTING = {
    "cli/test_runs.py": "the commands run end to end",
    "controllers/test_copies.py": "copies and threads of every law",
    "controllers/test_laws.py": "the four laws' classes",
    "controllers/test_properties.py": "properties every law has",
    "controllers/test_reference_implementation.py": "a second implementation of the laws",
    "model/test_urdf_crosscheck.py": "Pinocchio's model of every robot against yourdfpy's",
    "study/test_user_laws.py": "laws of one's own on every engine",
}
#: Test folders that are not parts of the package: the reliability catalogue by concern,
#: the documentation's promises, and the paper's setup and rerun (paper.py, reproduction.py).
OTHER_FOLDERS = {"reliability", "docs", "paper", "data"}


def test_the_tests_mirror_the_package():
    parts = {p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    folders = {p.name for p in TESTS.iterdir() if p.is_dir() and p.name != "__pycache__"}
    assert parts <= folders and folders <= parts | OTHER_FOLDERS, folders ^ parts
    assert {p.stem for p in (TESTS / "reliability").glob("test_*.py")} == {
        "test_model", "test_viewer", "test_inputs", "test_cli", "test_studies"}
    for folder in folders - {"data"}:
        assert (TESTS / folder / "__init__.py").exists(), folder
    for part in parts:
        for test in (TESTS / part).glob("test_*.py"):
            module = test.stem.removeprefix("test_")
            name = f"{part}/{test.name}"
            assert (PACKAGE / part / f"{module}.py").exists() or name in CROSS_CUTTING, name
