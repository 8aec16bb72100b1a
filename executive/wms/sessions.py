"""The WMS service's and client's zenoh configurations, and the robot driver's presence key.

Built on the robot protocol's :func:`executive.backends.zenoh.transport.session_config`
(nothing implicit: the given endpoints only, multicast scouting off). Without a file, the
service is a router listening on ``wms.endpoints`` and the client connects to
:data:`DEFAULT_ENDPOINT` (the documented meeting point). A file (``wms.zenoh_config`` or
``--zenoh-config``) is zenoh's own JSON5 configuration (endpoints, ``access_control``,
``transport/auth``): the service takes it with its mode set to router, its listen endpoints
where the file gives none, and multicast scouting off; the client takes it as it is, with
multicast scouting off (and ``--connect`` replacing its connect endpoints where given).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import zenoh

from executive.backends.zenoh.protocol import KeyLayout
from executive.backends.zenoh.transport import session_config
from executive.config.loading import LoadedCell
from executive.config.schema import WmsConfig

DEFAULT_ENDPOINT = WmsConfig().endpoints[0]  # tcp/127.0.0.1:7450


class ZenohConfigError(ValueError):
    """A zenoh configuration file that cannot be read (one line: the file and zenoh's reason)."""


def _from_file(path: Path) -> zenoh.Config:
    if not path.is_file():
        raise ZenohConfigError(f"{path}: file not found")
    try:
        return zenoh.Config.from_file(str(path))
    except (zenoh.ZError, ValueError, OSError) as error:
        raise ZenohConfigError(
            f"{path}: not a zenoh configuration ({str(error).splitlines()[0][:200]})"
        ) from None


def _endpoints_in(config: zenoh.Config, key: str) -> list[str]:
    value = json.loads(config.get_json(key))
    if isinstance(value, dict):  # per-mode endpoints: {"router": [...], "peer": [...]}
        value = value.get("router", [])
    return list(value or [])


def service_config(wms: WmsConfig, file: Path | None = None) -> zenoh.Config:
    """The service's zenoh configuration (see the module docstring).

    Raises:
        ZenohConfigError: ``file`` cannot be read.
    """
    if file is None:
        return session_config("router", listen=wms.endpoints)
    config = _from_file(file)
    config.insert_json5("mode", json.dumps("router"))
    config.insert_json5("scouting/multicast/enabled", json.dumps(False))
    given = json.loads(config.get_json("listen/endpoints"))
    if given is None or isinstance(given, dict):  # zenoh's per-mode defaults: not the file's
        config.insert_json5("listen/endpoints", json.dumps(list(wms.endpoints)))
    return config


def client_config(connect: Sequence[str] | None = None, file: Path | None = None) -> zenoh.Config:
    """A WMS client's zenoh configuration (``executive wms``, tests).

    Args:
        connect: Endpoints to connect to; None: the file's, else :data:`DEFAULT_ENDPOINT`.
        file: A zenoh JSON5 configuration (credentials, endpoints).

    Raises:
        ZenohConfigError: ``file`` cannot be read.
    """
    if file is None:
        return session_config("client", connect=list(connect or [DEFAULT_ENDPOINT]))
    config = _from_file(file)
    config.insert_json5("scouting/multicast/enabled", json.dumps(False))
    if connect:
        config.insert_json5("connect/endpoints", json.dumps(list(connect)))
    elif not _endpoints_in(config, "connect/endpoints"):
        config.insert_json5("connect/endpoints", json.dumps([DEFAULT_ENDPOINT]))
    return config


def driver_watch_config(cell: LoadedCell, connect_timeout_s: float = 1.0) -> zenoh.Config:
    """A client session to a zenoh cell's robot driver, for watching its liveliness token
    (opening fails within ``connect_timeout_s`` while no driver listens: the watcher tries again)."""
    backend = cell.config.backend
    return session_config(
        "client",
        connect=backend.endpoints,
        connect_timeout_s=connect_timeout_s,
        multicast_scouting=backend.multicast_scouting,
    )


def driver_presence_key(cell: LoadedCell) -> str | None:
    """The liveliness key of a zenoh cell's robot driver (docs/zenoh-robot.md); None for a cell
    whose robot is in this process (the simulator: always online)."""
    backend = cell.config.backend
    if backend.kind != "zenoh":
        return None
    return KeyLayout(backend.key_prefix).driver_alive
