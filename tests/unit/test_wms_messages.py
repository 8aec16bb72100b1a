"""The WMS protocol's messages, journal, queue and order validation (no zenoh, real SQLite)."""

from __future__ import annotations

import json
import random
from pathlib import Path

import pytest

from executive.config.loading import load_cell
from executive.wms.journal import Journal, TransitionRefused
from executive.wms.messages import InstantActions, MessageRejected, Order, decode
from executive.wms.order_queue import OrderQueue
from executive.wms.schemas import schema_texts
from executive.wms.validation import cell_for_order, order_problems

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "cell_configs" / "orders" / "shelf_035_example.json"
CAP = 64 * 1024


@pytest.fixture(scope="module")
def cell():
    return load_cell(ROOT / "cell_configs" / "shelf_035.yaml")


def example(**changes) -> dict:
    data = json.loads(EXAMPLE.read_text())
    for path, value in changes.items():
        target = data
        *parents, last = path.split("__")
        for part in parents:
            target = target[part]
        if value is _DELETE:
            del target[last]
        else:
            target[last] = value
    return data


_DELETE = object()


def error_types(data) -> list[tuple[str, str | None]]:
    payload = data if isinstance(data, bytes) else json.dumps(data).encode()
    with pytest.raises(MessageRejected) as raised:
        decode(Order, payload, max_bytes=CAP)
    return [(error.error_type, error.field) for error in raised.value.errors]


def test_the_shipped_example_order_decodes_and_fits_the_cell(cell):
    order = decode(Order, EXAMPLE.read_bytes(), max_bytes=CAP)
    assert (order.order_id, order.order_update_id, order.priority) == ("stow-0001", 0, 5)
    assert order_problems(order, cell) == []


@pytest.mark.parametrize(
    ("changes", "expected"),
    [
        ({"priority": 10}, ("invalid_field", "priority")),
        ({"priority": "5"}, ("wrong_type", "priority")),
        ({"priority": True}, ("wrong_type", "priority")),
        ({"item__mass_kg": _DELETE}, ("missing_field", "item.mass_kg")),
        ({"item__colour": "red"}, ("unknown_field", "item.colour")),
        ({"order_id": "a/b"}, ("invalid_field", "order_id")),
        ({"timestamp": "yesterday"}, ("invalid_field", "timestamp")),
        ({"timestamp": "2026-12-20T10:00:00"}, ("invalid_field", "timestamp")),
        ({"bin_contents": []}, ("invalid_field", "bin_contents")),
        ({"item__length_m": 1e999}, ("non_finite_number", None)),
        ({"item": [1, 2]}, ("wrong_type", "item")),
    ],
)
def test_a_malformed_order_is_rejected_with_a_typed_error_naming_the_field(changes, expected):
    assert expected in error_types(example(**changes))


@pytest.mark.parametrize(
    ("payload", "expected"),
    [
        (b"\xff\xfe garbage", "malformed_json"),
        (b"{not json", "malformed_json"),
        (b'{"header_id": NaN}', "non_finite_number"),
        (b'{"header_id": Infinity}', "non_finite_number"),
        (b"[1, 2, 3]", "wrong_type"),
        (b'"text"', "wrong_type"),
        (b"1" * 5000, "malformed_json"),
        (b"[" * 60000, "malformed_json"),
        (b" " * (CAP + 1), "payload_too_large"),
    ],
)
def test_garbage_is_rejected_with_a_typed_error(payload, expected):
    assert [kind for kind, _ in error_types(payload)] == [expected]


def test_random_bytes_never_escape_as_anything_but_a_rejection():
    generator = random.Random(0)
    for _ in range(300):
        payload = bytes(generator.randrange(256) for _ in range(generator.randrange(1, 200)))
        with pytest.raises(MessageRejected):
            decode(Order, payload, max_bytes=CAP)
        with pytest.raises(MessageRejected):
            decode(InstantActions, payload, max_bytes=CAP)


def test_another_major_version_is_unsupported():
    assert error_types(example(version="2.0.0")) == [("unsupported_version", "version")]


@pytest.mark.parametrize(
    ("changes", "expected"),
    [
        ({"destination__bin_id": "shelf_018"}, ("unknown_destination", "destination.bin_id")),
        ({"item__mass_kg": 1.3}, ("too_heavy", "item.mass_kg")),
        ({"item__thickness_m": 0.015}, ("thickness_out_of_range", "item.thickness_m")),
        ({"item__thickness_m": 0.09, "item__width_m": 0.2}, ("too_large_for_gripper", "item.thickness_m")),
        ({"item__width_m": 0.3}, ("inconsistent_dimensions", "item")),
        ({"item__length_m": 0.45}, ("no_free_space", "item.length_m")),
        (
            {"bin_contents": [dict(example()["bin_contents"][0], thickness_m=0.12, width_m=0.16)] * 3},
            ("no_free_space", "bin_contents"),
        ),
    ],
)
def test_an_order_the_cell_or_the_robot_cannot_take_is_rejected_with_its_reason(cell, changes, expected):
    order = decode(Order, json.dumps(example(**changes)).encode(), max_bytes=CAP)
    problems = [(error.error_type, error.field) for error in order_problems(order, cell)]
    assert expected in problems


def test_the_order_cell_spawns_the_orders_item_and_contents(cell):
    order = decode(Order, EXAMPLE.read_bytes(), max_bytes=CAP)
    order_cell = cell_for_order(order, cell)
    item_box = order_cell.config.table_item.object.random_box
    assert item_box.size_m.min == item_box.size_m.max == (0.16, 0.27, 0.04)
    assert item_box.density_kg_m3.min * 0.16 * 0.27 * 0.04 == pytest.approx(0.6)
    contents = [choice.random_box.size_m.min for choice in order_cell.config.shelf_objects.objects]
    assert contents == [(0.16, 0.04, 0.27), (0.15, 0.04, 0.26), (0.17, 0.035, 0.28)]
    assert cell.config.table_item.object.random_box.size_m.min != (0.16, 0.27, 0.04)  # the original is kept


def test_the_queue_runs_higher_priority_first_and_fifo_within_a_priority():
    queue = OrderQueue()
    for sequence, (order_id, priority) in enumerate([("a", 1), ("b", 9), ("c", 1), ("d", 9), ("e", 5)]):
        queue.push(order_id, 0, priority, sequence)
    queue.push("c", 1, 9, 2)  # an update keeps its first sequence with the update's priority
    assert queue.remove("e") is not None
    assert [queue.pop().order_id for _ in range(len(queue))] == ["b", "c", "d", "a"]
    assert queue.pop() is None


def test_the_journal_keeps_one_row_per_update_and_recovers_what_was_running(tmp_path):
    path = tmp_path / "journal.sqlite3"
    journal = Journal(path)
    body = EXAMPLE.read_text()
    for sequence, order_id in enumerate(["a", "b", "c"]):
        journal.accept(
            order_id=order_id, order_update_id=0, priority=5, sequence=sequence, body=body, accepted_at="t"
        )
    journal.accept(
        order_id="b", order_update_id=1, priority=7, sequence=1, body=body, accepted_at="t", replaces=0
    )
    journal.start("a", 0, "t")
    with pytest.raises(TransitionRefused):
        journal.start("a", 0, "t")
    journal.close()
    assert Journal(path)._db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"

    journal = Journal(path)  # as after a restart
    recovery = journal.recover(retries=0, error={"error_type": "interrupted_by_restart"}, ended_at="t")
    assert [row.order_id for row in recovery.failed] == ["a"]
    assert journal.get("a", 0).status == "FAILED"
    assert journal.get("a", 0).errors == [{"error_type": "interrupted_by_restart"}]
    assert [(row.order_id, row.order_update_id) for row in journal.waiting()] == [("b", 1), ("c", 0)]
    assert journal.get("b", 0).status == "REPLACED"
    assert journal.current("b").order_update_id == 1
    with pytest.raises(TransitionRefused):  # no order ends twice
        journal.end("a", 0, "FINISHED", ended_at="t")
    assert len(journal.rows()) == 4


def test_an_interrupted_order_is_queued_again_once_when_configured(tmp_path):
    journal = Journal(tmp_path / "journal.sqlite3")
    journal.accept(order_id="a", order_update_id=0, priority=5, sequence=0, body="{}", accepted_at="t")
    error = {"error_type": "interrupted_by_restart"}
    for expected_status in ("WAITING", "FAILED"):
        journal.start("a", 0, "t")
        journal.recover(retries=1, error=error, ended_at="t")
        assert journal.get("a", 0).status == expected_status
    row = journal.get("a", 0)
    assert (row.attempts, row.requeued) == (2, 1)


def test_the_shipped_json_schemas_match_the_models():
    folder = ROOT / "docs" / "wms-schemas"
    shipped = {path.name: path.read_text() for path in folder.glob("*.schema.json")}
    assert shipped == schema_texts(), "regenerate: .venv/bin/python -m executive.wms.schemas docs/wms-schemas"


def test_the_cell_files_keep_validating_with_the_robot_limits_and_wms_defaults(cell):
    assert cell.config.robot.max_payload_kg == 1.2
    assert (cell.config.robot.item_thickness_m.min, cell.config.robot.item_thickness_m.max) == (0.02, 0.05)
    assert cell.config.wms.endpoints == ["tcp/127.0.0.1:7450"]
    assert cell.config.wms.max_payload_bytes == 65536
    assert cell.config.wms.interrupted_retries == 0
