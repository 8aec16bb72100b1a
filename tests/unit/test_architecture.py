"""The composition root is the one place that builds the simulator.

``SimCell(...)`` may be called only inside the sim backend, by the composition root
(``executive/cell/open.py``, through the backend's session) and by the simulator's own tests
in ``tests/sim/``. The import contracts (``make lint``) hold the same for imports; this test
holds it for calls, which an import contract cannot see (a module handed the class).
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
ALLOWED = ("executive/backends/sim/", "executive/cell/open.py", "tests/sim/")
SCANNED = ("executive", "skills", "models", "perception", "benchmarks", "tests")


def simulator_constructions(source: str) -> list[int]:
    """Line numbers of every ``SimCell(...)`` call in ``source`` (a name or an attribute)."""
    lines = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Call):
            function = node.func
            name = function.id if isinstance(function, ast.Name) else getattr(function, "attr", None)
            if name == "SimCell":
                lines.append(node.lineno)
    return lines


def test_the_probe_finds_constructions_by_name_and_by_attribute():
    source = "a = SimCell(cell, 0)\nb = sim_module.SimCell(cell)\nc = SimCellular()\n"
    assert simulator_constructions(source) == [1, 2]


def test_only_the_sim_backend_the_composition_root_and_sim_tests_build_the_simulator():
    offenders = []
    for folder in SCANNED:
        for path in sorted((ROOT / folder).rglob("*.py")):
            relative = path.relative_to(ROOT).as_posix()
            if relative.startswith(ALLOWED):
                continue
            offenders += [f"{relative}:{line}" for line in simulator_constructions(path.read_text())]
    assert offenders == [], f"SimCell( outside the composition root: {offenders}"


def _project_imports() -> list[tuple[str, int, str, tuple[str, ...]]]:
    """(file, line, module, names) of every ``from <project module> import ...``, function
    bodies included (the lazy imports of the commands run only when a verb runs)."""
    found = []
    for folder in ("executive", "skills", "models", "perception", "benchmarks"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                    if node.module.split(".")[0] in ("executive", "skills", "models", "perception"):
                        names = tuple(alias.name for alias in node.names)
                        found.append((path.relative_to(ROOT).as_posix(), node.lineno, node.module, names))
    return found


def test_every_project_import_names_a_module_and_names_that_exist():
    import importlib

    missing = []
    for where, line, module_name, names in _project_imports():
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as error:
            missing.append(f"{where}:{line}: {error}")
            continue
        for name in names:
            if name != "*" and not hasattr(module, name):
                try:
                    importlib.import_module(f"{module_name}.{name}")
                except ModuleNotFoundError:
                    missing.append(f"{where}:{line}: {module_name} has no {name}")
    assert missing == []
