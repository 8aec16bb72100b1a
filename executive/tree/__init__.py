"""The behavior-tree executive: a cell YAML compiles to a py_trees tree that stows and verifies.

Layers, top to bottom (imports only point down):

- :mod:`executive.cell.run`: ticks a compiled tree on the simulated cell, logs, records
  video, handles preemption and builds the run report.
- :mod:`executive.tree.compiler`: the pure YAML-to-tree compiler.
- :mod:`executive.tree.skill_leaves` and :mod:`executive.tree.cell_leaves`: the behaviours.
- :mod:`executive.tree.services`: what leaves may ask of the cell (perceive, plan, execute,
  measure), the only boundary tests replace.
- :mod:`executive.tree.keys` and :mod:`executive.tree.records`: the blackboard's keys and
  the typed values stored under them.
"""

from executive.tree.compiler import compile_tree

__all__ = ["compile_tree"]
