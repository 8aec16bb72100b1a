"""The stow-order service end to end: ``executive serve`` (real simulator, real SQLite) and
``executive wms submit`` over loopback zenoh.

(a) The shipped example order, submitted with ``wms submit --wait``, is stowed for real in
the simulator and ends FINISHED with its report (the one real stow of the default suite);
meanwhile a second order waits, and its bigger update id replaces it; resubmitting the
example is DUPLICATE. (b) kill -9 of the service with two orders queued and one running,
then a restart: the queue is recovered, the interrupted order FAILED
``interrupted_by_restart``, nothing lost or run twice. Every process has a generous guard
and is killed at teardown.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from executive.wms.client import WmsClient
from executive.wms.layout import WmsKeys
from executive.wms.sessions import client_config
from tests.integration.wms_support import (
    ENV,
    EXAMPLE,
    ROOT,
    RUN_GUARD_S,
    Serve,
    cell_copy,
    free_port,
    journal_rows,
    order,
    wait_for,
)

KEYS = WmsKeys("stow", "shelf_035")


def actions(*entries: dict) -> bytes:
    return json.dumps(
        {"header_id": 0, "timestamp": "2026-12-20T10:00:00Z", "version": "1.0.0", "actions": list(entries)}
    ).encode()


@pytest.fixture
def service(tmp_path):
    started: list[Serve] = []

    def start(*args: str, **wms) -> tuple[Serve, int]:
        port = free_port()
        cell = cell_copy(tmp_path / "cell", port, **wms)
        serve = Serve(tmp_path / "serve.log", str(cell), "--heuristic", *args).start()
        started.append(serve)
        serve.wait_ready()
        return serve, port

    yield start
    for serve in started:
        serve.kill()


def test_an_order_submitted_with_wms_submit_is_stowed_and_finished_and_again_is_duplicate(service, tmp_path):
    serve, port = service()
    endpoint = f"tcp/127.0.0.1:{port}"
    report_path = tmp_path / "report.json"
    submit = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "executive.cli",
            "wms",
            "submit",
            str(EXAMPLE),
            "--wait",
            "--connect",
            endpoint,
        ]
        + ["--report", str(report_path)],
        cwd=ROOT,
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        with WmsClient(client_config([endpoint]), KEYS) as client:
            running = wait_for(
                lambda: (s := client.order_state("stow-0001")) is not None and s.status == "RUNNING" and s,
                "the example order RUNNING",
            )
            assert running.attempts == 1
            # A second order waits behind the running one; a bigger update id replaces it.
            first = client.submit(json.dumps(order("stow-0002", priority=1)).encode())
            assert (first.result, first.status) == ("ACCEPTED", "WAITING")
            update = client.submit(
                json.dumps(order("stow-0002", update_id=1, priority=3, mass_kg=0.5)).encode()
            )
            assert (update.result, update.status) == ("ACCEPTED", "WAITING")
            waiting = client.order_state("stow-0002")
            assert (waiting.status, waiting.order_update_id, waiting.priority) == ("WAITING", 1, 3)
            cell_state = client.cell_state()
            assert [(w.order_id, w.order_update_id) for w in cell_state.waiting] == [("stow-0002", 1)]
            stale = client.submit(json.dumps(order("stow-0002", update_id=0)).encode())
            assert stale.result == "DUPLICATE"  # update 0 was accepted once: a retry changes nothing
            canceled = client.instant_actions(
                actions({"action_id": "c1", "action_type": "cancel_order", "order_id": "stow-0002"})
            )
            assert [r.result for r in canceled.results] == ["FINISHED"]
            assert client.order_state("stow-0002").status == "CANCELED"
        output, _ = submit.communicate(timeout=RUN_GUARD_S)
    finally:
        if submit.poll() is None:
            submit.kill()
    assert submit.returncode == 0, output
    lines = output.splitlines()
    assert lines[0] == "order stow-0001 update 0: ACCEPTED (WAITING)", output
    assert any("RUNNING (executing transport)" in line for line in lines), output
    assert any(line.startswith("stow-0001 update 0: FINISHED: success True") for line in lines), output
    report = json.loads(report_path.read_text())
    assert report["success"] is True and report["cell"] == "shelf_035"
    assert [step["status"] for step in report["steps"]] == ["succeeded", "succeeded", "succeeded"]
    assert sum(1 for entry in report["objects"] if entry["role"] == "shelf") == 3  # the order's 3 contents

    again = subprocess.run(
        [sys.executable, "-m", "executive.cli", "wms", "submit", str(EXAMPLE), "--connect", endpoint],
        cwd=ROOT,
        env=ENV,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert again.returncode == 0, again.stderr
    assert again.stdout.splitlines()[0] == "order stow-0001 update 0: DUPLICATE (FINISHED)"
    rows = journal_rows(tmp_path / "cell" / "journal.sqlite3")
    assert [(r[0], r[1], r[2], r[3]) for r in rows] == [
        ("stow-0001", 0, "FINISHED", 1),
        ("stow-0002", 0, "REPLACED", 0),
        ("stow-0002", 1, "CANCELED", 0),
    ]
    assert serve.stop() == 143


def test_a_killed_service_recovers_its_queue_and_reports_the_interrupted_order(service, tmp_path):
    serve, port = service("--paused")
    endpoint = f"tcp/127.0.0.1:{port}"
    journal = tmp_path / "cell" / "journal.sqlite3"
    with WmsClient(client_config([endpoint]), KEYS) as client:
        for order_id, priority in (("wait-a", 5), ("wait-b", 5), ("run-c", 9)):
            assert client.submit(json.dumps(order(order_id, priority=priority)).encode()).result == "ACCEPTED"
        assert [w.order_id for w in client.cell_state().waiting] == ["run-c", "wait-a", "wait-b"]
        client.instant_actions(actions({"action_id": "r1", "action_type": "resume"}))
        wait_for(
            lambda: (s := client.order_state("run-c")) is not None and (s.step or "").startswith("executing"),
            "run-c executing a skill",
        )
    serve.kill()  # SIGKILL: no cleanup of any kind
    assert serve.process.returncode == -9
    assert [(r[0], r[2]) for r in journal_rows(journal)] == [
        ("wait-a", "WAITING"),
        ("wait-b", "WAITING"),
        ("run-c", "RUNNING"),
    ]

    serve.start()
    serve.wait_ready(count=2)
    assert "2 waiting, 1 interrupted by a restart, 0 queued again; queue paused" in serve.output()
    with WmsClient(client_config([endpoint]), KEYS) as client:
        interrupted = client.order_state("run-c")
        assert interrupted.status == "FAILED"
        assert [e.error_type for e in interrupted.errors] == ["interrupted_by_restart"]
        assert (interrupted.attempts, interrupted.requeued) == (1, 0)
        state = client.cell_state()
        assert [w.order_id for w in state.waiting] == ["wait-a", "wait-b"]
        assert (state.failed_count, state.running) == (1, None)
        again = client.submit(json.dumps(order("run-c", priority=9)).encode())
        assert (again.result, again.status) == ("DUPLICATE", "FAILED")  # a WMS retry does not run it twice
        client.instant_actions(
            actions(
                {"action_id": "c1", "action_type": "cancel_order", "order_id": "wait-a"},
                {"action_id": "c2", "action_type": "cancel_order", "order_id": "wait-b"},
            )
        )
        assert client.cell_state().canceled_count == 2
    rows = journal_rows(journal)
    assert [(r[0], r[2], r[3]) for r in rows] == [
        ("wait-a", "CANCELED", 0),
        ("wait-b", "CANCELED", 0),
        ("run-c", "FAILED", 1),
    ]
    assert serve.stop() == 143
