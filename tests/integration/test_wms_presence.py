"""A zenoh cell's robot presence: while its driver's liveliness token is absent, orders are
REJECTED ``robot_offline`` and the cell state says the robot is offline; once a driver's
token appears (here a bare zenoh router holding it, as ``executive robot-server`` declares
it: docs/zenoh-robot.md), orders are accepted; when it vanishes the robot is offline again.
Real ``executive serve`` (paused: nothing runs), real zenoh on loopback."""

from __future__ import annotations

import json
import time

import yaml
import zenoh

from executive.backends.zenoh.transport import session_config
from executive.wms.client import WmsClient
from executive.wms.layout import WmsKeys
from executive.wms.sessions import client_config
from tests.integration.wms_support import ROOT, Serve, cell_copy, free_port, order

GUARD_S = 30


def wait_online(client: WmsClient, online: bool) -> None:
    deadline = time.monotonic() + GUARD_S
    while client.cell_state().robot_online != online:
        assert time.monotonic() < deadline, f"robot_online never became {online}"
        time.sleep(0.1)


def test_orders_are_rejected_while_the_robot_driver_is_offline(tmp_path):
    port, driver_port = free_port(), free_port()
    cell = cell_copy(tmp_path / "cell", port, source=ROOT / "cell_configs" / "shelf_035_zenoh.yaml")
    data = yaml.safe_load(cell.read_text())
    data["backend"]["endpoints"] = [f"tcp/127.0.0.1:{driver_port}"]
    cell.write_text(yaml.safe_dump(data, sort_keys=False))
    serve = Serve(tmp_path / "serve.log", str(cell), "--heuristic", "--paused").start()
    try:
        serve.wait_ready()
        with WmsClient(client_config([f"tcp/127.0.0.1:{port}"]), WmsKeys("stow", "shelf_035")) as client:
            assert client.cell_state().robot_online is False
            refused = client.submit(json.dumps(order("while-offline")).encode())
            assert refused.result == "REJECTED"
            assert [error.error_type for error in refused.errors] == ["robot_offline"]
            with zenoh.open(session_config("router", listen=[f"tcp/127.0.0.1:{driver_port}"])) as driver:
                token = driver.liveliness().declare_token(data["backend"]["key_prefix"] + "/v1/alive/driver")
                wait_online(client, True)
                assert client.submit(json.dumps(order("while-online")).encode()).result == "ACCEPTED"
                token.undeclare()
                wait_online(client, False)
        assert "robot driver OFFLINE" in serve.output()
        assert serve.stop() == 143
    finally:
        serve.kill()
