"""Synthetic scenarios for tests and benchmarks: N vessels in a line, any ports."""

from __future__ import annotations

import random
import socket
from pathlib import Path

from sitl.autopilot.streams import TELEMETRY_MESSAGES


def _ephemeral_low() -> int:
    """The lowest port the kernel hands out to unbound sockets (Linux's ip_local_port_range)."""
    try:
        return int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return 32768  # Linux's default, and below the IANA dynamic range elsewhere


def free_port_block(count: int) -> int:
    """A base port with ``count`` consecutive UDP ports free on loopback right now.

    The block lies below the ephemeral range: a client socket that connects without binding
    (a ground station, a load generator) is given an ephemeral port, and must not take one of
    the block's ports before the simulator binds it.
    """
    high = max(_ephemeral_low(), 10000 + 2 * count) - count
    for _ in range(200):
        base = random.randint(10000, high)
        socks = []
        try:
            for k in range(count):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("127.0.0.1", base + k))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise RuntimeError("no free block of UDP ports")


#: zeta = m23 / m22 of the CyberShip II presets
ZETA_M = 0.0323905325443787

_VESSEL = """\
[[vessel]]
id = {id}
role = "{role}"
control_point_offset_m = {zeta}
max_surge_force_n = {surge}
max_yaw_moment_nm = {yaw}
sim = {{ initial = {{ x_m = {x}, y_m = {y}, psi_rad = 0.0 }} }}
"""

_FOLLOWER = """\
leader = {leader}
desired_distance_m = 4.0
desired_bearing_deg = 45.0
min_separation_m = 1.5
comm_range_m = 10.0
gains = {{ k_distance = 10.0, k_bearing = 3.0, k_heading = 5.0, k_surge = 20.0, k_sway = 20.0, \
k_yaw_rate = 20.0, eta_decay_per_s = 10.0, gamma_theta_s = 0.1, gamma_psi_s = 0.1, \
gamma_o1_m = 1.0, gamma_o2_rad = 1.0, gamma_a = 0.1, gamma_b_m = 0.1 }}
[vessel.funnels]
upper = {{ initial = 2.2, final = 0.1, decay_per_s = 0.2 }}
lower = {{ initial = 1.0, final = 0.1, decay_per_s = 0.2 }}
bearing = {{ initial = 3.141592653589793, final = 0.5, decay_per_s = 0.1 }}
heading = {{ initial = 6.283185307179586, final = 0.1, decay_per_s = 0.3 }}
surge = {{ initial = 10.0, final = 0.1, decay_per_s = 0.3 }}
sway = {{ initial = 100.0, final = 0.5, decay_per_s = 0.01 }}
yaw_rate = {{ initial = 10.0, final = 0.1, decay_per_s = 0.3 }}
"""


#: Autopilot parameters for a fleet driven by ground stations alone, with no companion: no
#: RC receiver and nothing feeding the RC input, so the radio failsafe (``FS_THR_ENABLE``,
#: on in the fleet's file) would hold from boot and send any vessel that leaves HOLD back
#: there at once. A boat driven so is set up the same way.
GCS_ONLY_PARAMS: dict[str, float] = {"FS_THR_ENABLE": 0}


def line_fleet_toml(
    vessels: int,
    port_base: int,
    gcs_output: str = "",
    rates_hz: dict[str, float] | None = None,
    duration_s: float = 600.0,
    physics_rate_hz: float = 1000.0,
    params: dict[str, float] | None = None,
    zenoh_port: int | None = None,
    control_rate_hz: float = 200.0,
    spacing_m: float = 20.0,
    chain: bool = False,
) -> str:
    """A leader and ``vessels - 1`` followers ``spacing_m`` apart along the east axis, at rest;
    each follows the leader, or with ``chain`` the vessel before it.

    The followers carry the paper's follower-1 design but do not start in formation, so the
    scenario marks the funnel conditions as deliberately unchecked. ``params``: autopilot
    parameters over the fleet's parameter file (``[sim.autopilot.params]``).
    """
    lines = [
        "[scenario]",
        f'name = "line_{vessels}"',
        f"duration_s = {duration_s}",
        "[controller]",
        f"control_rate_hz = {control_rate_hz}",
        "[mavlink]",
        f"port_base = {port_base}",
        f'gcs_output = "{gcs_output}"',
        "[zenoh]",
        f'connect = ["tcp/127.0.0.1:{zenoh_port}"]' if zenoh_port else "connect = []",
        "[checks]",
        "allow_funnel_condition_violation = true",
        "[sim]",
        f"physics_rate_hz = {physics_rate_hz}",
        "log_rate_hz = 50.0",
        "[sim.router]",
        f'listen = ["tcp/127.0.0.1:{zenoh_port}"]' if zenoh_port else "listen = []",
    ]
    if params:
        lines.append("[sim.autopilot.params]")
        lines += [f"{name} = {value}" for name, value in params.items()]
    if rates_hz:
        lines.append("[sim.autopilot.rates_hz]")
        for name in TELEMETRY_MESSAGES:
            if name in rates_hz:
                lines.append(f"{name} = {rates_hz[name]}")
    lines += ["[[sim.leader_path]]", "t_start_s = 0.0", "surge_mps = 0.2"]
    for k in range(vessels):
        lines.append(
            _VESSEL.format(
                id=k,
                role="leader" if k == 0 else "follower",
                zeta=ZETA_M,
                surge=10.0,
                yaw=2.0,
                x=0.0,
                y=spacing_m * k,
            )
        )
        if k > 0:
            lines.append(_FOLLOWER.format(leader=k - 1 if chain else 0))
    return "\n".join(lines) + "\n"


def pair_toml(
    port_base: int,
    zenoh_port: int,
    leader_speed_mps: float = 0.2,
    follower_max_surge_n: float = 500.0,
    radio_range_m: float = 10.0,
    leader_max_age_s: float = 0.25,
    gcs_output: str = "",
    duration_s: float = 600.0,
    params: dict[str, float] | None = None,
    control_rate_hz: float = 200.0,
    outer_gain_per_sample_max: float | None = None,
) -> str:
    """The paper's pair 1-0 (leader and follower 1 of Case 2) on chosen ports, no obstacle;
    ``params``: autopilot parameters over the fleet's file; the controller at
    ``control_rate_hz`` (the paper's 200 Hz), its outer gains capped per sample at
    ``outer_gain_per_sample_max`` if given (``[controller]``)."""
    extra = ["[sim.autopilot.params]", *(f"{k} = {v}" for k, v in params.items())] if params else []
    cap = (
        []
        if outer_gain_per_sample_max is None
        else [f"outer_gain_per_sample_max = {outer_gain_per_sample_max}"]
    )
    return "\n".join(
        [
            "[scenario]",
            'name = "pair"',
            f"duration_s = {duration_s}",
            "[controller]",
            f"control_rate_hz = {control_rate_hz}",
            *cap,
            "[mavlink]",
            f"port_base = {port_base}",
            f'gcs_output = "{gcs_output}"',
            "[zenoh]",
            f'connect = ["tcp/127.0.0.1:{zenoh_port}"]',
            "[companion]",
            "start_s = 0.5",
            f"leader_max_age_s = {leader_max_age_s}",
            "hold_last_s = 0.25",
            "[sim]",
            "physics_rate_hz = 1000.0",
            "log_rate_hz = 50.0",
            "[sim.router]",
            f'listen = ["tcp/127.0.0.1:{zenoh_port}"]',
            "[sim.radio]",
            f"range_m = {radio_range_m}",
            *extra,
            "[[sim.leader_path]]",
            "t_start_s = 0.0",
            f"surge_mps = {leader_speed_mps}",
            _VESSEL.format(id=0, role="leader", zeta=ZETA_M, surge=500.0, yaw=500.0, x=0.0, y=0.0),
            _VESSEL.format(
                id=1,
                role="follower",
                zeta=ZETA_M,
                surge=follower_max_surge_n,
                yaw=500.0,
                x=0.0,
                y=-5.0,
            ),
            _FOLLOWER.format(leader=0),
        ]
    )


def with_ports(scenario_toml: str, base: int) -> str:
    """A scenario (without [mavlink], [zenoh] or [sim.router] tables) moved to ports
    base..base+6: vessel endpoints from ``base``, the GCS stream on base+4, the Zenoh router on
    base+5, the dashboard's stream on base+6."""
    return (
        scenario_toml
        + f'\n[mavlink]\nport_base = {base}\ngcs_output = "127.0.0.1:{base + 4}"\n'
        + f'dashboard_output = "127.0.0.1:{base + 6}"\n'
        + f'[zenoh]\nconnect = ["tcp/127.0.0.1:{base + 5}"]\n'
        + f'[sim.router]\nlisten = ["tcp/127.0.0.1:{base + 5}"]\n'
    )
