"""Only authenticated WMS peers may order: the shipped zenoh configuration
(cell_configs/zenoh/wms_secure.json5: user-password authentication, access control with
default deny) with credentials from ``executive wms credentials``. An unauthenticated
session's order, a wrong password's and a monitor's never reach the journal (checked in the
journal, not by whether a session opened: a refused peer still opens); the ``wms`` user's
does; the monitor reads and follows the state."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import zenoh

from executive.wms.sessions import client_config
from tests.integration.wms_support import ENV, EXAMPLE, PREFIX, ROOT, Serve, free_port, journal_rows, order

SECURE = ROOT / "cell_configs" / "zenoh" / "wms_secure.json5"


def tries_to_order(config: zenoh.Config, order_id: str) -> list:
    """Puts and gets an order from a session of ``config``; the ok replies it got."""
    try:
        session = zenoh.open(config)
    except zenoh.ZError:
        return []  # a refused client does not even open
    with session:
        payload = json.dumps(order(order_id)).encode()
        session.put(f"{PREFIX}/order", payload)
        replies = session.get(
            f"{PREFIX}/order", payload=payload, timeout=2, consolidation=zenoh.ConsolidationMode.NONE
        )
        return [reply for reply in replies if reply.ok is not None]


def test_only_the_authenticated_wms_user_orders_and_a_monitor_reads_state(tmp_path):
    credentials = tmp_path / "credentials"
    made = subprocess.run(
        [sys.executable, "-m", "executive.cli", "wms", "credentials", str(credentials)]
        + ["--endpoint", f"tcp/127.0.0.1:{(port := free_port())}"],
        cwd=ROOT,
        env=ENV,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert made.returncode == 0, made.stderr
    secure = SECURE.read_text()
    dictionary = 'dictionary_file: "out/wms/credentials/usrpwd.txt"'
    assert secure.count('endpoints: ["tcp/127.0.0.1:7450"]') == 1 and secure.count(dictionary) == 1
    service_file = tmp_path / "service.json5"
    service_file.write_text(
        secure.replace('endpoints: ["tcp/127.0.0.1:7450"]', f'endpoints: ["tcp/127.0.0.1:{port}"]').replace(
            dictionary, f"dictionary_file: {json.dumps(str(credentials / 'usrpwd.txt'))}"
        )
    )
    journal = tmp_path / "journal.sqlite3"
    serve = Serve(
        tmp_path / "serve.log",
        str(ROOT / "cell_configs" / "shelf_035.yaml"),
        "--heuristic",
        "--paused",
        "--zenoh-config",
        str(service_file),
        "--journal",
        str(journal),
    ).start()
    try:
        serve.wait_ready()
        endpoint = f"tcp/127.0.0.1:{port}"
        peer = client_config([endpoint])
        peer.insert_json5("mode", json.dumps("peer"))  # a refused peer opens without an error
        wrong = client_config(file=credentials / "wms_client.json5")
        wrong.insert_json5("transport/auth/usrpwd/password", json.dumps("not-the-password"))
        assert tries_to_order(peer, "anonymous-peer") == []
        assert tries_to_order(client_config([endpoint]), "anonymous-client") == []
        assert tries_to_order(wrong, "wrong-password") == []
        monitor_file = credentials / "monitor_client.json5"
        assert tries_to_order(client_config(file=monitor_file), "monitor") == []
        time.sleep(0.5)
        assert journal_rows(journal) == []

        # The monitor reads and follows the state.
        with zenoh.open(client_config(file=monitor_file)) as monitor:
            heard = []
            monitor.declare_subscriber(f"{PREFIX}/state", lambda sample: heard.append(sample))
            replies = [
                r
                for r in monitor.get(f"{PREFIX}/state", timeout=5, consolidation=zenoh.ConsolidationMode.NONE)
            ]
            assert [json.loads(r.ok.payload.to_string())["cell_id"] for r in replies if r.ok] == ["shelf_035"]
            deadline = time.monotonic() + 10
            while not heard and time.monotonic() < deadline:
                time.sleep(0.1)
            assert heard, "no state heartbeat reached the monitor"

        submitted = subprocess.run(
            [sys.executable, "-m", "executive.cli", "wms", "submit", str(EXAMPLE)]
            + ["--zenoh-config", str(credentials / "wms_client.json5")],
            cwd=ROOT,
            env=ENV,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert submitted.returncode == 0, submitted.stdout + submitted.stderr
        assert submitted.stdout.splitlines()[0] == "order stow-0001 update 0: ACCEPTED (WAITING)"
        assert [(row[0], row[2]) for row in journal_rows(journal)] == [("stow-0001", "WAITING")]
        assert serve.stop() == 143
    finally:
        serve.kill()
