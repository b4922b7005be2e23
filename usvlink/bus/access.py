"""Who may say what on the fleet's bus: user/password authentication and access control.

Zenoh routers check every session's user and password against a dictionary file and filter
every message by its sender and key (Zenoh 1.x ``transport.auth.usrpwd`` and
``access_control``). ``fleet_acl`` is the fleet's policy, deny by default: every authenticated
session may subscribe and hold liveliness subscriptions; the companion of vessel ``i``
(user ``usv<i>``) may publish only under ``usv/<i>/`` and hold only its own liveliness token; the
simulator (user ``sim``) publishes the radio relay and the sensors; the dashboard only reads.
Credentials are ``user:password`` files, mode 0600.
"""

from __future__ import annotations

import os
import secrets
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from usvlink.bus import keys
from usvlink.errors import EndpointError

SIM_USER = "sim"
DASHBOARD_USER = "dashboard"
#: a companion host's own Zenoh router, linked to the simulator's (docs/deployment.md)
RELAY_USER = "relay"
PASSWORD_BYTES = 18


def vessel_user(vessel_id: int) -> str:
    return f"usv{vessel_id}"


@dataclass(frozen=True)
class Credentials:
    user: str
    password: str


def write_credentials(path: Path, creds: Credentials) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as fh:
        fh.write(f"{creds.user}:{creds.password}\n")


def load_credentials(path: Path) -> Credentials:
    try:
        user, sep, password = path.read_text(encoding="utf-8").strip().partition(":")
    except OSError as exc:
        raise EndpointError(f"{path}: cannot read bus credentials: {exc.strerror}") from exc
    if not sep or not user or not password:
        raise EndpointError(f"{path}: bus credentials are one line, user:password")
    return Credentials(user, password)


def wait_for_credentials(path: Path, timeout_s: float = 60.0) -> Credentials:
    """Credentials from a file that its run may still be writing (the dashboard starts first)."""
    deadline = time.monotonic() + timeout_s
    while not path.exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    return load_credentials(path)


def make_fleet_credentials(directory: Path, vessel_ids: list[int]) -> dict[str, Path]:
    """New credentials for every party, one file each, and the router's dictionary
    (``dictionary.txt``); returns the files by user."""
    users = [SIM_USER, DASHBOARD_USER, RELAY_USER, *(vessel_user(v) for v in vessel_ids)]
    files: dict[str, Path] = {}
    lines = []
    for user in users:
        creds = Credentials(user, secrets.token_urlsafe(PASSWORD_BYTES))
        files[user] = directory / f"{user}.cred"
        write_credentials(files[user], creds)
        lines.append(f"{creds.user}:{creds.password}")
    dictionary = directory / "dictionary.txt"
    fd = os.open(dictionary, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as fh:
        fh.write("\n".join(lines) + "\n")
    files["dictionary"] = dictionary
    return files


def _rule(rule_id: str, flows: list[str], messages: list[str], key_exprs: list[str]) -> Any:
    return {
        "id": rule_id,
        "permission": "allow",
        "flows": flows,
        "messages": messages,
        "key_exprs": key_exprs,
    }


def fleet_acl(vessel_ids: list[int], upstream_interfaces: Sequence[str] = ()) -> dict[str, Any]:
    """The router's access control for a fleet (deny by default). ``upstream_interfaces``: a
    companion host's router takes from its link to the simulator's router, on these network
    interfaces, whatever that router sends (it has checked it; a router that opens the link
    cannot tell the other's user), and serves its own companions on loopback only."""
    read = ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"]
    write = ["put", "delete"]
    rules = [
        _rule("read", ["ingress", "egress"], read, ["**"]),
        _rule("deliver", ["egress"], [*write, "liveliness_token"], ["**"]),
        _rule("simulator", ["ingress"], [*write, "liveliness_token"], ["**"]),
    ]
    subjects: list[dict[str, Any]] = [
        {"id": "anyone authenticated"},
        {"id": SIM_USER, "usernames": [SIM_USER]},
    ]
    policies = [
        {"rules": ["read", "deliver"], "subjects": ["anyone authenticated"]},
        {"rules": ["simulator"], "subjects": [SIM_USER]},
    ]
    # a companion host's router forwards its own companions' samples and tokens, which its own
    # copy of this access control has checked vessel by vessel
    rules.append(
        _rule(
            "relayed",
            ["ingress"],
            [*write, "liveliness_token"],
            [f"{keys.ROOT}/*/**", keys.ALL_LOCKSTEP_DONE],
        )
    )
    subjects.append({"id": RELAY_USER, "usernames": [RELAY_USER]})
    policies.append({"rules": ["relayed"], "subjects": [RELAY_USER]})
    if upstream_interfaces:
        subjects.append({"id": "upstream", "interfaces": list(upstream_interfaces)})
        policies.append({"rules": ["simulator"], "subjects": ["upstream"]})
    for vid in vessel_ids:
        user = vessel_user(vid)
        own = f"{keys.ROOT}/{vid}/**"
        # its own keys, and its lockstep answer when the simulator runs in lockstep
        rules.append(_rule(f"own keys {vid}", ["ingress"], write, [own, keys.lockstep_done(vid)]))
        rules.append(
            _rule(f"own token {vid}", ["ingress"], ["liveliness_token"], [keys.alive(vid)])
        )
        subjects.append({"id": user, "usernames": [user]})
        policies.append({"rules": [f"own keys {vid}", f"own token {vid}"], "subjects": [user]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }
