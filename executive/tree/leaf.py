"""The base of every leaf: services from ``setup``, a blackboard client, typed key access."""

from __future__ import annotations

import dataclasses
from typing import Any

import py_trees

from executive.tree import keys
from executive.tree.records import StepRecord
from executive.tree.services import TreeServices


class CellLeaf(py_trees.behaviour.Behaviour):
    """A leaf that talks to the cell through :class:`TreeServices`.

    Args:
        name: The node's name (shown in the tree and the log).
        step: The configured step this leaf belongs to (its ``/steps/<step>`` namespace),
            or None for cell-wide leaves.
        reads: Keys it reads.
        writes: Keys it writes (and may read).
    """

    def __init__(
        self, name: str, step: str | None, reads: tuple[keys.Key, ...] = (), writes: tuple[keys.Key, ...] = ()
    ):
        super().__init__(name=name)
        self.step = step
        self.services: TreeServices | None = None
        self.blackboard = self.attach_blackboard_client(name=name)
        for key in reads:
            keys.register(self.blackboard, key, write=False)
        for key in writes:
            keys.register(self.blackboard, key, write=True)
        if step is not None:
            keys.register(self.blackboard, keys.STEP_RECORD.of(step), write=True)

    def setup(self, **kwargs: Any) -> None:
        """Called once by ``BehaviourTree.setup(services=...)`` before the first tick.

        Stores the services; must never touch the robot.
        """
        services = kwargs.get("services")
        if services is None:
            raise KeyError(f"{self.name}: setup needs services=...")
        self.services = services

    def read(self, key: keys.Key, default: Any = None) -> Any:
        """The typed value under ``key``."""
        return keys.read(self.blackboard, key, default)

    def write(self, key: keys.Key, value: Any) -> None:
        """Writes a typed value under ``key``."""
        keys.write(self.blackboard, key, value)

    def record(self) -> StepRecord:
        """This leaf's step record (a fresh one while the step has not started)."""
        assert self.step is not None
        return self.read(keys.STEP_RECORD.of(self.step), StepRecord(skill=self.step))

    def update_record(self, **changes: Any) -> StepRecord:
        """Replaces fields of this leaf's step record."""
        assert self.step is not None
        record = dataclasses.replace(self.record(), **changes)
        self.write(keys.STEP_RECORD.of(self.step), record)
        return record

    def note_history(self, line: str) -> None:
        """Appends one line to the step record's history."""
        self.update_record(history=(*self.record().history, line))
