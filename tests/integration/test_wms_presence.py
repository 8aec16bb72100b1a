"""A zenoh cell's robot presence. (a) While its driver's liveliness token is absent, orders
are REJECTED ``robot_offline`` and the cell state says the robot is offline; once a driver's
token appears (here a bare zenoh router holding it, as ``executive robot-server`` declares
it: docs/zenoh-robot.md), orders are accepted; when it vanishes the robot is offline again
(real ``executive serve``, paused: nothing runs). (b) A real ``executive robot-server --sim``
killed (SIGKILL) while an order executes a skill: the order ends FAILED ``robot_offline``
and the next one is REJECTED ``robot_offline``. Real zenoh on loopback."""

from __future__ import annotations

import json
import time

import yaml
import zenoh

from executive.backends.zenoh.transport import session_config
from executive.wms.client import WmsClient
from executive.wms.layout import WmsKeys
from executive.wms.sessions import client_config
from tests.integration.test_zenoh_robot import RobotServer
from tests.integration.wms_support import (
    ROOT,
    Serve,
    cell_copy,
    free_port,
    order,
    wait_for,
    zenoh_service_cell,
)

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


def test_a_running_order_fails_robot_offline_when_its_driver_is_killed(tmp_path):
    """A real ``executive robot-server --sim`` process serves the robot; the order runs over
    zenoh until a skill executes; the driver is SIGKILLed: the order ends FAILED
    ``robot_offline``, the service goes on answering, and the next order is REJECTED
    ``robot_offline`` while no driver is there."""
    port, driver_port = free_port(), free_port()
    cell = zenoh_service_cell(tmp_path / "cell", port, driver_port, "stow/shelf_035_vanish")
    driver = RobotServer(cell, tmp_path / "driver.log").start()
    serve = Serve(tmp_path / "serve.log", str(cell), "--heuristic").start()
    try:
        driver.wait_ready()
        serve.wait_ready()
        with WmsClient(client_config([f"tcp/127.0.0.1:{port}"]), WmsKeys("stow", "shelf_035")) as client:
            wait_online(client, True)
            assert client.submit(json.dumps(order("vanish-1")).encode()).result == "ACCEPTED"
            running = wait_for(
                lambda: (
                    (s := client.order_state("vanish-1")) is not None
                    and s.status == "RUNNING"
                    and (s.step or "").startswith("executing")
                    and s
                ),
                "vanish-1 RUNNING, executing a skill",
            )
            print(f"\nkilling the driver while vanish-1 is {running.step!r}")
            driver.kill()  # SIGKILL: the driver's liveliness token vanishes with its process
            assert driver.process.returncode == -9
            ended = wait_for(
                lambda: (s := client.order_state("vanish-1")) is not None and s.status != "RUNNING" and s,
                "vanish-1 ended",
            )
            assert ended.status == "FAILED", ended
            assert [error.error_type for error in ended.errors] == ["robot_offline"], ended.errors
            assert serve.alive()
            state = client.cell_state()
            assert (state.robot_online, state.running, state.failed_count) == (False, None, 1)
            refused = client.submit(json.dumps(order("vanish-2")).encode())
            assert refused.result == "REJECTED"
            assert [error.error_type for error in refused.errors] == ["robot_offline"]
        assert "Traceback" not in serve.output()
        assert serve.stop() == 143
    finally:
        driver.kill()
        serve.kill()
