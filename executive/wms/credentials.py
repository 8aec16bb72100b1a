"""Credentials for the secured WMS service: zenoh's user-password dictionary and client files.

:func:`write_credentials` (``executive wms credentials FOLDER``) writes, each readable by its
owner only (mode 0600):

- ``usrpwd.txt``: zenoh's ``transport/auth/usrpwd/dictionary_file``, one ``user:password``
  line per user (``wms``: may order; ``monitor``: may read state), as the service's
  configuration (cell_configs/zenoh/wms_secure.json5) names it;
- ``wms_client.json5`` and ``monitor_client.json5``: a client configuration per user (client
  mode, the endpoint, the user and password) for ``executive wms --zenoh-config FILE``.

Passwords are 32 random URL-safe characters from :mod:`secrets`. Running it again replaces
them (every client then needs its new file).
"""

from __future__ import annotations

import json
import os
import secrets
from pathlib import Path

USERS = ("wms", "monitor")  # the users the shipped access control knows


def _write_private(path: Path, text: str) -> None:
    handle = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(handle, "w") as stream:
        stream.write(text)
    os.chmod(path, 0o600)


def client_file_text(user: str, password: str, endpoint: str) -> str:
    """A WMS client's zenoh configuration (JSON5) logging in as ``user``."""
    config = {
        "mode": "client",
        "connect": {"endpoints": [endpoint]},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {"auth": {"usrpwd": {"user": user, "password": password}}},
    }
    return f"// zenoh client configuration for the WMS user {user!r} (executive wms credentials)\n" + (
        json.dumps(config, indent=2) + "\n"
    )


def write_credentials(folder: Path, endpoint: str) -> dict[str, Path]:
    """Writes the dictionary and the client files into ``folder`` (created); returns their paths."""
    folder.mkdir(parents=True, exist_ok=True)
    passwords = {user: secrets.token_urlsafe(24) for user in USERS}
    written = {"dictionary": folder / "usrpwd.txt"}
    _write_private(
        written["dictionary"], "".join(f"{user}:{password}\n" for user, password in passwords.items())
    )
    for user, password in passwords.items():
        written[user] = folder / f"{user}_client.json5"
        _write_private(written[user], client_file_text(user, password, endpoint))
    return written
