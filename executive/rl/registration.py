"""The gymnasium ids of the cell's environments, registered when this module is imported.

``import executive.rl.registration`` (or the id's module prefix, which gymnasium imports
itself) before ``gymnasium.make``::

    gymnasium.make("executive.rl.registration:Stowing/LowLevel-v0", cell="cell_configs/shelf_035.yaml")
    gymnasium.make("Stowing/Primitive-v0", cell=...)   # after the import

Keyword arguments: ``cell`` (a cell file or a loaded cell; required) and ``render_mode``
(only None). The environments are :mod:`executive.rl.envs`.
"""

from __future__ import annotations

from executive.rl.dependencies import require

gymnasium = require("gymnasium")

LOW_LEVEL_ID = "Stowing/LowLevel-v0"
PRIMITIVE_ID = "Stowing/Primitive-v0"
ENTRY_POINTS = {
    LOW_LEVEL_ID: "executive.rl.envs:LowLevelStowingEnv",
    PRIMITIVE_ID: "executive.rl.envs:PrimitiveStowingEnv",
}
ID_OF_ENVIRONMENT = {"low_level": LOW_LEVEL_ID, "primitive": PRIMITIVE_ID}  # executive.rl.methods' kinds


def register_environments() -> None:
    """Registers both ids with gymnasium (once; a second call does nothing)."""
    for env_id, entry_point in ENTRY_POINTS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point)


register_environments()
