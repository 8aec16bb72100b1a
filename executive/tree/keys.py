"""Every blackboard key of the tree: one constant per key, each with its type.

Keys are absolute and namespaced: ``/cell/...`` for the whole run, ``/steps/<skill>/...``
for one configured step (a fallback that runs another skill writes under the step it
belongs to). Leaves register exactly the keys they read or write and go through
:func:`read` / :func:`write`, which check the value's type, so a key collision or a wrong
value fails loudly at the leaf that caused it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import py_trees

from executive.success_check import SuccessReport
from executive.tree.records import ExecutionResult, PlannedParameters, StepRecord, Verification
from skills.scene import SceneState


@dataclass(frozen=True)
class Key:
    """One absolute blackboard key and the type of its value."""

    path: str
    value_type: type
    meaning: str


@dataclass(frozen=True)
class StepKey:
    """A key that exists once per configured step, under ``/steps/<skill>/``."""

    name: str
    value_type: type
    meaning: str

    def of(self, step: str) -> Key:
        """The key of ``step``."""
        return Key(f"{STEPS_NAMESPACE}/{step}/{self.name}", self.value_type, self.meaning)


CELL_NAMESPACE = "/cell"
STEPS_NAMESPACE = "/steps"

SCENE = Key(f"{CELL_NAMESPACE}/scene", SceneState, "the latest perceived scene (Perceive writes it)")
CELL_VERDICT = Key(f"{CELL_NAMESPACE}/verdict", SuccessReport, "the cell's success check (VerifyCell)")
STOP_REASON = Key(f"{CELL_NAMESPACE}/stop_reason", str, "why a guard stopped the tree")
OPERATOR_REQUEST = Key(f"{CELL_NAMESPACE}/operator_request", str, "why the run stopped for a person")
ABORT_REASON = Key(f"{CELL_NAMESPACE}/abort_reason", str, "why an abort fallback ended the run")
LAST_PLAN = Key(f"{CELL_NAMESPACE}/last_plan", PlannedParameters, "the last planner result (goal errors)")

STEP_PARAMETERS = StepKey("parameters", PlannedParameters, "parameters for the next execution (Plan)")
STEP_EXECUTION = StepKey("execution", ExecutionResult, "how the last execution ended (Execute)")
STEP_VERIFICATION = StepKey("verification", Verification, "the last verification (Verify)")
STEP_RECORD = StepKey("record", StepRecord, "attempts, fallbacks and outcome (the report's entry)")


class BlackboardTypeError(TypeError):
    """A value of the wrong type was written to, or found under, a key."""


def register(client: py_trees.blackboard.Client, key: Key, *, write: bool) -> None:
    """Registers ``key`` on ``client`` for reading, or for reading and writing."""
    access = py_trees.common.Access.WRITE if write else py_trees.common.Access.READ
    client.register_key(key.path, access=access)


def write(client: py_trees.blackboard.Client, key: Key, value: Any) -> None:
    """Writes ``value`` under ``key`` after checking its type."""
    if not isinstance(value, key.value_type):
        raise BlackboardTypeError(f"{key.path} takes {key.value_type.__name__}, got {type(value).__name__}")
    client.set(key.path, value)


def read(client: py_trees.blackboard.Client, key: Key, default: Any = None) -> Any:
    """The value under ``key`` (type-checked), or ``default`` while it is unset."""
    if not client.exists(key.path):
        return default
    value = client.get(key.path)
    if not isinstance(value, key.value_type):
        raise BlackboardTypeError(
            f"{key.path} holds {type(value).__name__}, expected {key.value_type.__name__}"
        )
    return value


def clear() -> None:
    """Empties the (process-wide) blackboard: call before each run and each test."""
    py_trees.blackboard.Blackboard.clear()
