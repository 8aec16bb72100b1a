"""A WMS client written only from docs/wms.md: it imports only zenoh, json and the standard
library, and takes its key expressions and message bodies from the document's example blocks
(``<!-- example: NAME VERB KEY -->`` before each JSON block). Only the endpoint is the test's
(a free loopback port, given to ``executive serve`` in a zenoh JSON5 file, as the document says).

The default test runs the documented order, state and cancel exchange against a paused
service (nothing stows); the test that follows the documented order to FINISHED stows for
real and is ``slow`` (tests/integration/conftest.py marks it; the default suite's real stow
is test_wms_service.py's).
"""

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import zenoh

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "wms.md"
EXAMPLE = re.compile(r"<!-- example: (\w+) (\w+) (\S+) -->\n```json\n(.*?)\n```", re.S)
GUARD_S = 300


def examples() -> dict:
    found = {
        name: (verb, key, json.loads(body)) for name, verb, key, body in EXAMPLE.findall(DOC.read_text())
    }
    assert set(found) == {
        "order",
        "order_ack",
        "instant_actions",
        "instant_actions_ack",
        "order_state",
        "cell_state",
    }
    return found


def start_service(folder: Path, paused: bool):
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    listen = folder / "listen.json5"
    listen.write_text(json.dumps({"listen": {"endpoints": [f"tcp/127.0.0.1:{port}"]}}))
    log = folder / "serve.log"
    command = [sys.executable, "-m", "executive.cli", "serve", str(ROOT / "cell_configs" / "shelf_035.yaml")]
    command += ["--heuristic", "--zenoh-config", str(listen), "--journal", str(folder / "journal.sqlite3")]
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    process = subprocess.Popen(
        command + (["--paused"] if paused else []),
        cwd=ROOT,
        env=env,
        stdout=log.open("w"),
        stderr=subprocess.STDOUT,
    )
    deadline = time.monotonic() + GUARD_S
    while "takes stow orders under" not in log.read_text():
        assert process.poll() is None and time.monotonic() < deadline, log.read_text()
        time.sleep(0.1)
    return process, port


def open_session(port: int):
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps("client"))
    config.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    config.insert_json5("scouting/multicast/enabled", json.dumps(False))
    return zenoh.open(config)


def get_one(session, key: str, payload=None) -> dict:
    kwargs = {"timeout": 10, "consolidation": zenoh.ConsolidationMode.NONE}
    if payload is not None:
        kwargs["payload"] = json.dumps(payload)
    replies = [reply for reply in session.get(key, **kwargs) if reply.ok is not None]
    assert len(replies) == 1, key
    return json.loads(replies[0].ok.payload.to_string())


def submit_documented_order(session, docs, states: list):
    verb, order_key, order_body = docs["order"]
    _, state_key, documented_state = docs["order_state"]
    assert (verb, docs["order_state"][0]) == ("get", "subscribe")
    session.declare_subscriber(
        state_key, lambda sample: states.append(json.loads(sample.payload.to_string()))
    )
    time.sleep(0.3)
    ack = get_one(session, order_key, order_body)
    _, ack_key, documented_ack = docs["order_ack"]
    assert ack_key == order_key
    assert set(ack) == set(documented_ack)
    assert (ack["result"], ack["order_id"]) == (documented_ack["result"], order_body["order_id"])
    _, cell_key, documented_cell = docs["cell_state"]
    cell = get_one(session, cell_key)
    assert set(cell) == set(documented_cell)
    return state_key, documented_state


def wait_for_status(states: list, statuses: set) -> dict:
    deadline = time.monotonic() + GUARD_S
    while not (states and states[-1]["status"] in statuses):
        assert time.monotonic() < deadline, states[-1:] or "no state"
        time.sleep(0.1)
    return states[-1]


def stop(process) -> None:
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
        try:
            process.wait(timeout=120)
        except subprocess.TimeoutExpired:
            process.kill()


def test_a_plain_zenoh_client_from_the_docs_orders_reads_state_and_cancels(tmp_path):
    docs = examples()
    process, port = start_service(tmp_path, paused=True)
    try:
        states: list = []
        with open_session(port) as session:
            state_key, documented_state = submit_documented_order(session, docs, states)
            order_id = docs["order"][2]["order_id"]
            assert get_one(session, state_key)["status"] == "WAITING"
            waiting = get_one(session, docs["cell_state"][1])["waiting"]
            assert [entry["order_id"] for entry in waiting] == [order_id]
            verb, actions_key, actions_body = docs["instant_actions"]
            answer = get_one(session, actions_key, actions_body)
            documented_answer = docs["instant_actions_ack"][2]
            assert set(answer) == set(documented_answer)
            assert answer["results"] == documented_answer["results"]
            final = wait_for_status(states, {"FINISHED", "FAILED", "CANCELED"})
            assert set(final) == set(documented_state)
            assert final["status"] == "CANCELED"
            assert [error["error_type"] for error in final["errors"]] == ["canceled"]
    finally:
        stop(process)
    assert process.returncode == 143


def test_a_plain_zenoh_client_from_the_docs_follows_its_order_to_finished(tmp_path):
    docs = examples()
    process, port = start_service(tmp_path, paused=False)
    try:
        states: list = []
        with open_session(port) as session:
            _, documented_state = submit_documented_order(session, docs, states)
            final = wait_for_status(states, {"FINISHED", "FAILED", "CANCELED"})
            assert set(final) == set(documented_state)
            assert final["status"] == "FINISHED", final["errors"]
            assert final["report"]["success"] is True
            assert any(state["status"] == "RUNNING" and state["step"] for state in states)
    finally:
        stop(process)
