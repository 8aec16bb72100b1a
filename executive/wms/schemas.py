"""The JSON Schemas of the WMS messages, generated from the pydantic models (docs/wms-schemas/).

Regenerate after changing :mod:`executive.wms.messages`::

    .venv/bin/python -m executive.wms.schemas docs/wms-schemas

``tests/unit/test_wms_messages.py`` fails while the shipped files differ from the models.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from executive.wms.messages import CellState, InstantActions, InstantActionsAck, Order, OrderAck, OrderState

MESSAGES = {
    "order": Order,
    "instant_actions": InstantActions,
    "order_ack": OrderAck,
    "instant_actions_ack": InstantActionsAck,
    "order_state": OrderState,
    "cell_state": CellState,
}


def schema_texts() -> dict[str, str]:
    """File name -> JSON Schema text (draft 2020-12, as pydantic writes it) of every message."""
    return {
        f"{name}.schema.json": json.dumps(model.model_json_schema(), indent=2, sort_keys=True) + "\n"
        for name, model in MESSAGES.items()
    }


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python -m executive.wms.schemas FOLDER", file=sys.stderr)
        return 2
    folder = Path(argv[0])
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in schema_texts().items():
        (folder / name).write_text(text)
        print(f"wrote {folder / name}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
