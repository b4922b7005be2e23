"""Crafted dashboard snapshots and fixed-size renders, shared by the dashboard tests."""

from __future__ import annotations

from typing import Any

from rich.console import Console

from usvlink.dashboard.model import FleetSnapshot, MavlinkView, VesselView
from usvlink.dashboard.render import build_layout, update_layout, vessel_table


def follower(vessel_id: int, **readings: object) -> VesselView:
    """A healthy follower of vessel 0 (link ok, inside its bounds), with ``readings`` over."""
    base: dict[str, object] = {
        "mavlink": MavlinkView(0.4, 240.0, 0.0, "MANUAL", True, False),
        "alive": True,
        "link": "OK",
        "leader_age_s": 0.01,
        "in_radio_range": True,
        "min_separation_m": 1.5,
        "comm_range_m": 10.0,
        "loop_rate_hz": 200.0,
    }
    return VesselView(vessel_id, "follower", 0, **{**base, **readings})


def fleet(**changes: object) -> FleetSnapshot:
    leader = VesselView(
        0,
        "leader",
        None,
        MavlinkView(0.2, 240.0, 0.0, "AUTO", True, False),
        alive=True,
        state_rate_hz=200.0,
    )
    vessels = (
        leader,
        follower(1, distance_m=4.02, funnel_margin=0.6, obstacle_distance_m=6.2,
                 tau_u_n=1.2, tau_r_nm=-0.3, latency_ms_p99=1.1),
        follower(2, distance_m=5.0, funnel_margin=0.5, obstacle_distance_m=8.0,
                 tau_u_n=0.5, tau_r_nm=0.1, latency_ms_p99=1.0),
    )  # fmt: skip
    snap = FleetSnapshot("paper_case2", 42.5, 1.0, "RUNNING", vessels)
    return FleetSnapshot(**{**snap.__dict__, **changes})


def replace_vessel(snap: FleetSnapshot, vid: int, **changes: object) -> FleetSnapshot:
    vessels = tuple(
        VesselView(**{**v.__dict__, **changes}) if v.vessel_id == vid else v for v in snap.vessels
    )
    return FleetSnapshot(**{**snap.__dict__, "vessels": vessels})


def render(snap: FleetSnapshot, width: int = 120, height: int = 40) -> tuple[str, Console]:
    console = Console(
        width=width, height=height, record=True, force_terminal=True, color_system="truecolor"
    )
    layout = build_layout()
    update_layout(layout, snap, width, height)
    console.print(layout)
    return console.export_text(), console


def style_of(console: Console, snap: FleetSnapshot, text: str, width: int = 120) -> str:
    """The style of the table segment that holds ``text``."""
    for line in console.render_lines(vessel_table(snap, width), console.options):
        for seg in line:
            if text in seg.text:
                return str(seg.style)
    raise AssertionError(f"{text!r} not rendered")


def unlabelled_axes(figure: Any) -> list[str]:
    """Axes of a matplotlib figure whose x or y label lacks a quantity and a unit in
    brackets (only the bottom row of a shared-x column names time)."""
    bad = []
    for ax in figure.axes:
        y = ax.get_ylabel()
        if not y or "[" not in y or y.startswith("["):
            bad.append(f"y {y!r}")
        x = ax.get_xlabel()
        bottom = ax.get_subplotspec() is None or ax.get_subplotspec().is_last_row()
        if bottom and (not x or "[" not in x or x.startswith("[")):
            bad.append(f"x {x!r}")
    return bad
