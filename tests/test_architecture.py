"""The layout's rules, read from the import statements of the package's own files.

Models (plant/, camera/, controllers/) know no master and no FMU; the shells in
fmus/<ModelIdentifier>/ import models and the glue; the master (cosim/) imports no shell;
nothing of the package imports benchmarks/ or tests/; the package's modules form no
import cycle; the package's own code is never looked up by a constructed name.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from pendulum3d.fmus.catalogue import FMUS

ROOT = Path(__file__).resolve().parents[1]
#: Repository folder -> its import name.
PACKAGES = {
    "api": "pendulum3d",
    "plant": "pendulum3d.plant",
    "camera": "pendulum3d.camera",
    "controllers": "pendulum3d.controllers",
    "fmus": "pendulum3d.fmus",
    "cosim": "pendulum3d.cosim",
    "remote": "pendulum3d.remote",
}
#: Packages (and modules) that import no master and no FMU: the models and the wire
#: format of the remote controller, which the bridge FMU bundles.
MODELS = (
    "pendulum3d.plant",
    "pendulum3d.camera",
    "pendulum3d.controllers",
    "pendulum3d.remote.wire",
)
GLUE = ("pendulum3d.fmus.glue", "pendulum3d.fmus.controller")


def _module_name(path: Path) -> str:
    folder, *rest = path.relative_to(ROOT).with_suffix("").parts
    name = ".".join([PACKAGES[folder], *rest])
    return name.removesuffix(".__init__")


def _imports(path: Path, top_level_only: bool = False) -> set[str]:
    """Absolute names of the modules ``path`` imports (relative imports resolved)."""
    tree = ast.parse(path.read_text(), str(path))
    package = _module_name(path).rsplit(".", 1)[0] if path.name != "__init__.py" else None
    package = package or _module_name(path)
    nodes = tree.body if top_level_only else ast.walk(tree)
    names = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                module = f"{base}.{node.module}" if node.module else base
            else:
                module = node.module or ""
            names.add(module)
            names |= {f"{module}.{alias.name}" for alias in node.names}
    return names


def _files(*folders: str) -> list[Path]:
    return sorted(p for folder in folders for p in (ROOT / folder).rglob("*.py"))


def _shells() -> list[Path]:
    return [source.shell_path for source in FMUS.values()]


@pytest.mark.parametrize(
    "path", [*_files("plant", "camera", "controllers"), ROOT / "remote" / "wire.py"], ids=str
)
def test_models_import_no_master_no_fmu_no_benchmark(path):
    bad = sorted(
        name
        for name in _imports(path)
        if name.startswith(("pendulum3d.cosim", "pendulum3d.fmus", "benchmarks", "tests"))
        or name.split(".")[0] in ("cosim", "fmus", "pythonfmu", "fmpy")
    )
    assert not bad, f"{path.relative_to(ROOT)} imports {bad}"


@pytest.mark.parametrize("path", _shells(), ids=lambda p: p.parent.name)
def test_shells_import_models_and_glue_only(path):
    ours = {name for name in _imports(path) if name.startswith("pendulum3d")}
    bad = sorted(
        name
        for name in ours
        if not name.startswith(MODELS) and not any(name.startswith(g) for g in GLUE)
    )
    assert not bad, f"{path.relative_to(ROOT)} imports {bad}"


def test_the_master_imports_no_shell_and_no_benchmark():
    shell_packages = tuple(f"pendulum3d.fmus.{identifier}" for identifier in FMUS)
    for path in _files("cosim"):
        bad = sorted(
            name
            for name in _imports(path)
            if name.startswith(shell_packages) or name.split(".")[0] in ("benchmarks", "tests")
        )
        assert not bad, f"{path.relative_to(ROOT)} imports {bad}"


def test_the_package_never_looks_its_own_code_up_by_a_constructed_name():
    for path in _files(*PACKAGES):
        text = path.read_text()
        assert "import_module(" not in text, path
        assert "__import__(" not in text, path


def test_no_import_cycles_between_the_package_modules():
    """Module-level imports only: a function-level import is the usual way to defer one."""
    modules = {_module_name(path): path for path in _files(*PACKAGES)}
    graph = {
        name: {
            target
            for imported in _imports(path, top_level_only=True)
            for target in (imported, imported.rsplit(".", 1)[0])
            if target in modules and target != name
        }
        for name, path in modules.items()
    }
    # a package imports its submodules only through its own __init__: drop parent edges
    # from a submodule to its package (importing pendulum3d.x.y runs pendulum3d.x first)
    for name, targets in graph.items():
        graph[name] = {t for t in targets if not name.startswith(t + ".")}
    state: dict[str, int] = {}

    def visit(name: str, trail: list[str]) -> None:
        state[name] = 1
        for target in sorted(graph[name]):
            if state.get(target) == 1:
                cycle = trail[trail.index(target) :] + [target] if target in trail else [target]
                raise AssertionError(f"import cycle: {' -> '.join(cycle)}")
            if target not in state:
                visit(target, [*trail, target])
        state[name] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name, [name])


def test_nothing_below_the_python_api_imports_it():
    """pendulum3d (api/: simulate, sweep, design, the Gymnasium environment) stands on the
    master and the models; they never import it back."""
    top = ("pendulum3d.simulation", "pendulum3d.gym")
    for path in _files(*(folder for folder in PACKAGES if folder != "api")):
        bad = sorted(n for n in _imports(path) if n == "pendulum3d" or n.startswith(top))
        assert not bad, f"{path.relative_to(ROOT)} imports {bad}"
