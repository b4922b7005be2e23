"""Zenoh sessions with explicit endpoints and no multicast scouting.

Zenoh and fork() do not mix: processes that open a session are started with subprocess/spawn.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import zenoh


@dataclass(frozen=True)
class BusConfig:
    """How a process joins the bus."""

    mode: str = "client"  # "router" (the sitl process), "peer" or "client"
    connect: tuple[str, ...] = ("tcp/127.0.0.1:7447",)
    listen: tuple[str, ...] = ()


def zenoh_config(cfg: BusConfig) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(cfg.mode))
    conf.insert_json5("connect/endpoints", json.dumps(list(cfg.connect)))
    conf.insert_json5("listen/endpoints", json.dumps(list(cfg.listen)))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    if cfg.mode != "router":
        # open at once and keep trying: processes of a fleet may start before its router
        conf.insert_json5("connect/timeout_ms", "-1")
        conf.insert_json5("connect/exit_on_failure", "false")
    return conf


def open_session(cfg: BusConfig) -> zenoh.Session:
    """A session; close it (it is a context manager) when done."""
    return zenoh.open(zenoh_config(cfg))
