"""Zenoh sessions for every wamrt process (``open_session``) and the key expressions of one arm.

Topology (docs/telemetry.md): the daemon opens a session in ``[zenoh] mode`` (default ``peer``) that *listens*
on ``[zenoh] listen`` (default ``tcp/127.0.0.1:7447``) and connects to ``[zenoh] connect`` (other daemons,
``zenohd`` routers). Every other process (emulator, dashboard, ``wamrt record``, user subscribers) connects
to the daemon's ``listen`` endpoints, then ``[zenoh] connect``:

- as a peer (default) it also listens on ``tcp/127.0.0.1:0`` (loopback, a free port). Zenoh peers do not
  forward for each other: without a listening endpoint a peer is unreachable for the other local peers
  (measured with zenoh 1.10: a subscriber next to the emulator then receives nothing of it). A peer starts
  before the daemon and (re)connects when the daemon comes up.
- with ``mode = "client"`` (other machines, see docs/telemetry.md) it listens nowhere and the daemon (or a
  ``zenohd``) routes for it; a client needs its peer or router up when it starts.

``wamrt replay`` stands in for the daemon (and the emulator) it recorded: its session listens on ``[zenoh]
listen`` and connects to ``[zenoh] connect`` as the daemon's does, so a dashboard started with the same
configuration reaches it.

Multicast scouting is off unless ``[zenoh] multicast_scouting`` is set, so by default nothing listens
beyond loopback. ``username``/``password`` (Zenoh usrpwd authentication) and ``tls_root_ca`` (for ``tls/``
endpoints) are passed through.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass
from typing import Any

from wamrt.config import ConfigError, ProcessConfig

LOCAL_PEER_ENDPOINT = "tcp/127.0.0.1:0"
ROLES = ("daemon", "emulator", "dashboard", "record", "replay", "client")
LISTENING_ROLES = ("daemon", "replay")
"""Roles whose session listens on ``[zenoh] listen`` (``replay`` takes the daemon's place on the network)."""
_ARM_CHARS = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-")


@dataclass(frozen=True, slots=True)
class ArmKeys:
    """The key expressions of one arm (``wam/<arm>/...``)."""

    arm: str

    @property
    def prefix(self) -> str:
        return f"wam/{self.arm}"

    @property
    def state(self) -> str:
        return f"wam/{self.arm}/state"

    @property
    def events(self) -> str:
        return f"wam/{self.arm}/events"

    @property
    def alive(self) -> str:
        return f"wam/{self.arm}/alive"

    @property
    def sim_truth(self) -> str:
        return f"wam/{self.arm}/sim/truth"

    @property
    def sim_cycles(self) -> str:
        return f"wam/{self.arm}/sim/cycles"

    @property
    def sim_alive(self) -> str:
        return f"wam/{self.arm}/sim/alive"

    @property
    def pendant(self) -> str:
        return f"wam/{self.arm}/sim/rpc/pendant"

    def rpc(self, name: str) -> str:
        return f"wam/{self.arm}/rpc/{name}"


def arm_keys(cfg: ProcessConfig) -> ArmKeys:
    arm = cfg.zenoh.arm
    if not arm or not set(arm) <= _ARM_CHARS:
        raise ConfigError(f"zenoh.arm: must be a non-empty word of letters, digits, '_' or '-', got {arm!r}")
    return ArmKeys(arm)


def session_config(cfg: ProcessConfig, role: str, dictionary_file: str | None = None) -> Any:
    """The ``zenoh.Config`` for ``role`` (daemon | emulator | dashboard | record | replay | client).
    ``dictionary_file``: the usrpwd dictionary the daemon checks connecting peers against."""
    import zenoh

    if role not in ROLES:
        raise ValueError(f"unknown role {role!r} (roles: {', '.join(ROLES)})")
    z = cfg.zenoh
    if z.mode not in ("peer", "client", "router"):
        raise ConfigError(f"zenoh.mode: expected peer, client or router, got {z.mode!r}")
    if role in LISTENING_ROLES:
        listen = list(z.listen)
        connect = list(z.connect)
    else:
        listen = [LOCAL_PEER_ENDPOINT]
        connect = list(dict.fromkeys([*z.listen, *z.connect]))
    zc = zenoh.Config()
    zc.insert_json5("mode", json.dumps(z.mode))
    if z.mode != "client":
        zc.insert_json5("listen/endpoints", json.dumps(listen))
    zc.insert_json5("connect/endpoints", json.dumps(connect))
    zc.insert_json5("scouting/multicast/enabled", json.dumps(bool(z.multicast_scouting)))
    if z.username or z.password:
        if not (z.username and z.password):
            raise ConfigError("zenoh.username and zenoh.password must be given together")
        zc.insert_json5("transport/auth/usrpwd/user", json.dumps(z.username))
        zc.insert_json5("transport/auth/usrpwd/password", json.dumps(z.password))
        if dictionary_file is not None:
            zc.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(dictionary_file))
    if z.tls_root_ca:
        ca = os.path.expanduser(z.tls_root_ca)
        zc.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(ca))
    return zc


def open_session(cfg: ProcessConfig, role: str) -> Any:
    """Open the Zenoh session of a wamrt process. Raises ConfigError with the reason if Zenoh refuses
    the configuration (bad endpoint, port already in use, ...)."""
    import zenoh

    z = cfg.zenoh
    dictionary = None
    if role in LISTENING_ROLES and z.username and z.password:
        # The listening side checks connecting peers against a dictionary holding the same credentials;
        # Zenoh reads it at open, so it lives (mode 0600) only while the session opens.
        fd, dictionary = tempfile.mkstemp(prefix="wamrt-zenoh-users-", text=True)
        with os.fdopen(fd, "w") as f:
            f.write(f"{z.username}:{z.password}\n")
    try:
        zc = session_config(cfg, role, dictionary)
        return zenoh.open(zc)
    except ConfigError:
        raise
    except Exception as e:  # zenoh raises ZError for bad endpoints and bind failures
        raise ConfigError(f"zenoh: cannot open a {role} session: {e}") from e
    finally:
        if dictionary is not None:
            os.unlink(dictionary)
