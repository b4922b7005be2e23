"""Every Zenoh key expression of the fleet, in one place.

Direct keys (what a vessel publishes, what a real fleet listens to):

    usv/<id>/state      VesselState, from the vessel's own telemetry (codec.encode_state)
    usv/<id>/obstacles  ObstacleReport, the vessel's own detections
    usv/<id>/diag       controller diagnostics, JSON (codec.encode_diag)
    usv/<id>/alive      liveliness token of the vessel's companion

The simulated radio re-publishes what a receiver may hear under a receiver prefix:

    sim/radio/<rx>/usv/<id>/state

A controller is configured with the prefix it listens on: ``sim/radio/<rx>`` in simulation,
empty on a real fleet (then it listens to the direct keys).

Lockstep (``sitl --lockstep``, simulation only; codec.LockstepTick):

    sim/lockstep/clock  the simulator: everything due up to t has been published
    sim/lockstep/<id>   vessel <id>'s companion: done with its telemetry sample at t
"""

from __future__ import annotations

ROOT = "usv"
RADIO_ROOT = "sim/radio"


def state(vessel_id: int) -> str:
    return f"{ROOT}/{vessel_id}/state"


def obstacles(vessel_id: int) -> str:
    return f"{ROOT}/{vessel_id}/obstacles"


def diag(vessel_id: int) -> str:
    return f"{ROOT}/{vessel_id}/diag"


def alive(vessel_id: int) -> str:
    return f"{ROOT}/{vessel_id}/alive"


ALL_STATES = f"{ROOT}/*/state"
ALL_DIAG = f"{ROOT}/*/diag"
ALL_OBSTACLES = f"{ROOT}/*/obstacles"
ALL_ALIVE = f"{ROOT}/*/alive"
#: session-local only, never on the wire: wakes the simulator's lockstep read of the states
STATES_NUDGE = f"{ROOT}/_nudge/state"


LOCKSTEP_ROOT = "sim/lockstep"
LOCKSTEP_CLOCK = f"{LOCKSTEP_ROOT}/clock"
ALL_LOCKSTEP_DONE = f"{LOCKSTEP_ROOT}/*"


def lockstep_done(vessel_id: int) -> str:
    return f"{LOCKSTEP_ROOT}/{vessel_id}"


def radio_prefix(receiver_id: int) -> str:
    return f"{RADIO_ROOT}/{receiver_id}"


def heard(prefix: str, key: str) -> str:
    """The key under which a receiver with ``prefix`` hears ``key`` (itself if no prefix)."""
    return f"{prefix}/{key}" if prefix else key


def vessel_of(key: str) -> int | None:
    """The vessel id in a direct or radio key (``.../usv/<id>/...``), or None."""
    parts = str(key).split("/")
    for k in range(len(parts) - 2, -1, -1):
        if parts[k] == ROOT and k + 1 < len(parts) and parts[k + 1].isdigit():
            return int(parts[k + 1])
    return None
