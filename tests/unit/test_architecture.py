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
