"""A zenoh cell spawns the order's objects: ``executive serve`` runs an order with a
distinctive item (and bin contents) against a real ``executive robot-server --sim``; the
executive's reset carries them, and the scene the driver simulates (its ``scene`` reply, the
ground truth the executive perceives) has exactly those sizes and masses. Then, on the same
driver: objects that break its cell's rules are refused ``reset_failed`` in one line and
garbage ``malformed_request``, leaving its scene as it was; a reset without objects is the
cell file's own scene again (as before objects existed). Real zenoh on loopback."""

from __future__ import annotations

import json

import pytest
import zenoh

from executive.backends.zenoh import protocol
from executive.backends.zenoh.transport import session_config
from executive.wms.client import WmsClient
from executive.wms.layout import WmsKeys
from executive.wms.sessions import client_config
from tests.integration.test_wms_presence import wait_online
from tests.integration.test_zenoh_robot import RobotServer
from tests.integration.wms_support import Serve, free_port, order, wait_for, zenoh_service_cell

PREFIX = "stow/shelf_035_objects"
ITEM = {"length_m": 0.253, "width_m": 0.147, "thickness_m": 0.037, "mass_kg": 0.55}
CONTENTS = [  # the example's, one of them thinner and lighter than any the cell file draws
    {"sku": "BOX-0007", "length_m": 0.27, "width_m": 0.16, "thickness_m": 0.04, "mass_kg": 0.4},
    {"sku": "BOX-0008", "length_m": 0.26, "width_m": 0.15, "thickness_m": 0.021, "mass_kg": 0.09},
    {"sku": "BOX-0009", "length_m": 0.28, "width_m": 0.17, "thickness_m": 0.035, "mass_kg": 0.35},
]
ACTIONS = {"header_id": 0, "timestamp": "2026-12-20T10:00:00Z", "version": "1.0.0"}


def driver_call(session: zenoh.Session, verb: str, body: str) -> tuple[bool, dict]:
    """One command to the driver: (whether it was a result reply, the parsed body)."""
    key = protocol.KeyLayout(PREFIX).command(verb)
    replies = list(
        session.get(
            key, payload=body, timeout=protocol.RESET_TIMEOUT_S, consolidation=zenoh.ConsolidationMode.NONE
        )
    )
    assert len(replies) == 1, f"{key}: {len(replies)} replies"
    sample = replies[0].ok if replies[0].ok is not None else replies[0].err
    return replies[0].ok is not None, json.loads(sample.payload.to_bytes())


def scene_objects(session: zenoh.Session) -> dict[str, dict]:
    ok, body = driver_call(session, "scene", '{"protocol": 1}')
    assert ok, body
    return {entry["name"]: entry for entry in body["result"]["scene"]["objects"]}


def refused(session: zenoh.Session, objects_json: str, expected_type: str) -> str:
    ok, body = driver_call(
        session, "reset", f'{{"protocol": 1, "seed": 0, "rebuild": true, "objects": {objects_json}}}'
    )
    assert not ok, body
    error = protocol.ErrorReply.model_validate(body).error
    assert error.type == expected_type, error
    assert "\n" not in error.description
    return error.description


def test_a_zenoh_cell_spawns_the_order_item_and_contents(tmp_path):
    port, driver_port = free_port(), free_port()
    cell = zenoh_service_cell(tmp_path / "cell", port, driver_port, PREFIX)
    driver = RobotServer(cell, tmp_path / "driver.log").start()
    serve = Serve(tmp_path / "serve.log", str(cell), "--heuristic").start()
    body = order("objects-1", **ITEM)
    body["bin_contents"] = CONTENTS
    try:
        driver.wait_ready()
        serve.wait_ready()
        with WmsClient(client_config([f"tcp/127.0.0.1:{port}"]), WmsKeys("stow", "shelf_035")) as client:
            wait_online(client, True)
            assert client.submit(json.dumps(body).encode()).result == "ACCEPTED"
            wait_for(
                lambda: (
                    (s := client.order_state("objects-1")) is not None
                    and (s.step or "").startswith("executing")
                ),
                "objects-1 executing a skill",
            )
            with zenoh.open(session_config("client", connect=[f"tcp/127.0.0.1:{driver_port}"])) as session:
                spawned = scene_objects(session)  # a read: the lockstep driver does not move
            client.instant_actions(
                json.dumps(
                    {
                        **ACTIONS,
                        "actions": [
                            {"action_id": "c1", "action_type": "cancel_order", "order_id": "objects-1"}
                        ],
                    }
                ).encode()
            )
            ended = wait_for(
                lambda: (s := client.order_state("objects-1")) is not None and s.status != "RUNNING" and s,
                "objects-1 ended",
            )
            assert ended.status == "CANCELED", ended
        # The item lies flat (width x, length y, thickness z); the contents stand (width x,
        # thickness y, length z), nearest the lean wall first (docs/wms.md).
        expected = {
            "item": ((ITEM["width_m"], ITEM["length_m"], ITEM["thickness_m"]), ITEM["mass_kg"]),
            **{
                f"shelf_{index}": ((c["width_m"], c["thickness_m"], c["length_m"]), c["mass_kg"])
                for index, c in enumerate(CONTENTS)
            },
        }
        assert set(spawned) == set(expected), spawned.keys()
        for name, (size_m, mass_kg) in expected.items():
            assert spawned[name]["size_m"] == pytest.approx(size_m, abs=1e-9), name
            assert spawned[name]["mass_kg"] == pytest.approx(mass_kg, rel=1e-3), name

        with zenoh.open(session_config("client", connect=[f"tcp/127.0.0.1:{driver_port}"])) as session:
            no_room = json.dumps({"item": {"size_m": [0.15, 0.25, 0.3], "mass_kg": 0.5}})
            assert "shelf.width_m" in refused(session, no_room, "reset_failed")
            assert "objects.item.mass_kg" in refused(
                session, '{"item": {"size_m": [0.1, 0.2, 0.03], "mass_kg": "heavy"}}', "malformed_request"
            )
            assert "non-finite" in refused(
                session, '{"item": {"size_m": [0.1, 0.2, NaN], "mass_kg": 0.5}}', "malformed_request"
            )
            assert scene_objects(session)["item"]["size_m"] == pytest.approx(expected["item"][0], abs=1e-9)
            ok, reset = driver_call(session, "reset", '{"protocol": 1, "seed": 0, "rebuild": false}')
            assert ok, reset
            assert reset["result"]["rebuilt"] is True  # other objects than the scene's: a new simulator
            own = scene_objects(session)["item"][
                "size_m"
            ]  # the file's range: x 0.12-0.20, y 0.24-0.30, z 0.03-0.05
            assert own != pytest.approx(expected["item"][0], abs=1e-6)
            assert 0.12 <= own[0] <= 0.20 and 0.24 <= own[1] <= 0.30 and 0.03 <= own[2] <= 0.05, own
            ok, info = driver_call(session, "info", '{"protocol": 1}')
            assert ok and info["result"]["fresh"] is True, info
        assert driver.alive() and "Traceback" not in driver.output() + serve.output()
        assert serve.stop() == 143
    finally:
        driver.kill()
        serve.kill()
