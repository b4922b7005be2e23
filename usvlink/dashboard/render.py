"""Pure render functions: a ``FleetSnapshot`` in, rich renderables out.

The layout is built once (``build_layout``) and refreshed by ``update_layout``; every cell
function is small and testable with a fixed-width ``Console``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from rich import box
from rich.console import Group, JustifyMethod
from rich.layout import Layout
from rich.panel import Panel
from rich.table import Table
from rich.text import Text

from usvlink.companion.policy import LinkState
from usvlink.dashboard.map import fleet_map
from usvlink.dashboard.model import (
    DISTANCE_WARN_M,
    FUNNEL_WARN,
    HEARTBEAT_STALE_S,
    FleetSnapshot,
    RunState,
    Severity,
    VesselView,
    active_alarms,
    distance_alarm,
    distance_margin_m,
    obstacle_alarm,
)
from usvlink.scenario import Role

OK = "green"
WARN = "yellow"
ALARM = "bold red"
DIM = "dim"

#: A panel's border and padding, in columns.
PANEL_FRAME = 4
#: Warn when a distance comes this close (metres) to R_m or L, or a funnel margin below this.
#: Events with these words show in the alarm colour.
ALARM_WORDS = ("lost", "FAIL", "outside", "within", "GONE", "left", "no autopilot")
#: ... and these in the warning colour.
WARN_WORDS = ("near a bound",)
#: Warn above this MAVLink loss (per cent).
LOSS_WARN_PCT = 1.0


def _num(value: float | None, fmt: str, unit: str = "") -> str:
    return "--" if value is None else f"{value:{fmt}}{unit}"


def header(snap: FleetSnapshot) -> Text:
    state_style = {RunState.RUNNING: OK, RunState.WAITING: WARN}.get(snap.run_state, DIM)
    t = Text()
    t.append(f"{snap.scenario}  ", style="bold")
    t.append(f"t = {_num(snap.sim_time_s, '.1f', ' s')}  ")
    t.append(f"speed {_num(snap.speed_factor, '.2f', 'x')}  ")
    t.append(snap.run_state, style=state_style)
    t.append("  alarms ")
    t.append(str(snap.alarm_count), style=ALARM if snap.alarm_count else OK)
    if snap.alarm_count and snap.alarm_since_s is not None:
        t.append(f" (oldest since {snap.alarm_since_s:.1f} s)", style=ALARM)
    t.append("  warnings ")
    t.append(str(snap.warning_count), style=WARN if snap.warning_count else OK)
    return t


def heartbeat_cell(v: VesselView) -> Text:
    age = v.mavlink.heartbeat_age_s
    if age is None:
        return Text("none", style=ALARM)
    return Text(f"{age:.1f}s", style=ALARM if age > HEARTBEAT_STALE_S else OK)


def rate_cell(v: VesselView) -> Text:
    return Text(f"{v.mavlink.rate_hz:.0f}")


def loss_cell(v: VesselView) -> Text:
    loss = v.mavlink.loss_pct
    if loss is None:
        return Text("--", style=DIM)
    return Text(f"{loss:.0f}%", style=WARN if loss > LOSS_WARN_PCT else "")


def mode_cell(v: VesselView) -> Text:
    return Text(v.mavlink.mode, style="bold")


def armed_cell(v: VesselView) -> Text:
    m = v.mavlink
    if m.failsafe:
        return Text("FAILSAFE", style=ALARM)
    return Text("ARMED", style=WARN) if m.armed else Text("disarmed", style=DIM)


def link_cell(v: VesselView) -> Text:
    if v.role == Role.LEADER:
        return Text("publishing" if v.alive else "NO COMPANION", style=OK if v.alive else ALARM)
    if v.link == LinkState.LOST:
        return Text("LINK LOST", style=ALARM)
    if v.link == LinkState.OK:
        return Text("ok", style=OK)
    return Text("waiting", style=WARN)


def age_cell(v: VesselView) -> Text:
    """A follower's leader-state age; the leader's state rate."""
    if v.role == Role.LEADER:
        return Text(f"{v.state_rate_hz:.0f}/s")
    return Text(_num(v.leader_age_s, ".2f", "s"))


def radio_cell(v: VesselView) -> Text:
    if v.in_radio_range is None:
        return Text("--", style=DIM)
    return Text("in", style=DIM) if v.in_radio_range else Text("OUT", style=ALARM)


def distance_bar(distance: float, low: float, high: float, width: int = 8) -> str:
    """A small bar from R_m to L with the distance marked."""
    span = max(high - low, 1e-9)
    pos = round((min(max(distance, low), high) - low) / span * (width - 1))
    return "[" + "".join("|" if k == pos else "-" for k in range(width)) + "]"


def distance_cell(v: VesselView) -> Text:
    margin = distance_margin_m(v)
    d, low, high = v.distance_m, v.min_separation_m, v.comm_range_m
    if margin is None or d is None or low is None or high is None:
        return Text("--", style=DIM)
    style = ALARM if distance_alarm(v) else WARN if margin < DISTANCE_WARN_M else OK
    t = Text(f"{d:5.2f} m ", style=style)
    t.append(distance_bar(d, low, high), style=style)
    return t


def funnel_cell(v: VesselView) -> Text:
    if v.funnel_margin is None:
        return Text("--", style=DIM)
    style = ALARM if v.funnel_margin <= 0.0 else WARN if v.funnel_margin < FUNNEL_WARN else OK
    return Text(f"{v.funnel_margin:+.2f}", style=style)


def obstacle_cell(v: VesselView) -> Text:
    if v.obstacle_distance_m is None:
        return Text("--", style=DIM)
    style = ALARM if obstacle_alarm(v) else OK
    return Text(f"{v.obstacle_distance_m:5.2f} m", style=style)


def tau_u_cell(v: VesselView) -> Text:
    if v.tau_u_n is None:
        return Text("--", style=DIM)
    return Text(f"{v.tau_u_n:.1f}", style=WARN if v.saturated else "")


def tau_r_cell(v: VesselView) -> Text:
    if v.tau_r_nm is None:
        return Text("--", style=DIM)
    return Text(f"{v.tau_r_nm:.1f}", style=WARN if v.saturated else "")


def loop_cell(v: VesselView) -> Text:
    """The telemetry rate the companion measures; a warning when it is short of the asked."""
    if v.loop_rate_hz is None:
        return Text(_num(None, ".0f", "Hz"), style=DIM)
    return Text(_num(v.loop_rate_hz, ".0f", "Hz"), style=WARN if v.loop_rate_short else "")


def hold_cell(v: VesselView) -> Text:
    """How long the authority limit assumes a command is held; in the warning colour when
    the stream holds longer than the control period (an uneven or slow ODOMETRY stream)."""
    if v.hold_ms is None:
        return Text("--", style=DIM)
    return Text(_num(v.hold_ms, ".0f", "ms"), style=WARN if v.hold_long else "")


def p99_cell(v: VesselView) -> Text:
    return Text(_num(v.latency_ms_p99, ".1f", "ms"))


def name_cell(v: VesselView, alarmed: bool = False) -> Text:
    """The vessel's id and its leader's; in the alarm colour while it has an alarm."""
    name = Text(f"{v.vessel_id}", style="bold")
    name.append(" L" if v.role == Role.LEADER else f">{v.leader_id}", style=DIM)
    if alarmed:
        name.stylize(ALARM)
    return name


@dataclass(frozen=True)
class Column:
    """One heading, one quantity; ``drop``: the order in which narrow terminals lose it (0:
    never, higher goes first)."""

    heading: str
    cell: Callable[[VesselView], Text]
    drop: int = 0
    justify: JustifyMethod = "left"


#: The vessel table's columns, left to right.
COLUMNS = (
    Column("hb", heartbeat_cell, 3, "right"),
    Column("msg/s", rate_cell, 8, "right"),
    Column("loss", loss_cell, 7, "right"),
    Column("mode", mode_cell),
    Column("armed", armed_cell),
    Column("link", link_cell),
    Column("age", age_cell, 4, "right"),
    Column("radio", radio_cell, 5),
    Column("to leader", distance_cell),
    Column("funnel", funnel_cell, 2, "right"),
    Column("obstacle", obstacle_cell),
    Column("tau_u N", tau_u_cell, 6, "right"),
    Column("tau_r N m", tau_r_cell, 6, "right"),
    Column("loop", loop_cell, 9, "right"),
    Column("hold", hold_cell, 11, "right"),
    Column("p99", p99_cell, 10, "right"),
)


def fitting_columns(snap: FleetSnapshot, width: int) -> tuple[list[Column], list[Column]]:
    """(shown, dropped): whole columns dropped, most droppable first, until the rest fit in
    ``width`` at their widest cell; ids and states are never cut."""
    names = [name_cell(v).cell_len for v in snap.vessels] or [3]
    need = {
        c.heading: max([len(c.heading), *(c.cell(v).cell_len for v in snap.vessels)])
        for c in COLUMNS
    }
    shown = list(COLUMNS)
    dropped: list[Column] = []

    def total() -> int:
        return max(max(names), 3) + sum(need[c.heading] + 1 for c in shown)

    for c in sorted((c for c in COLUMNS if c.drop), key=lambda c: -c.drop):
        if total() <= width:
            break
        shown.remove(c)
        dropped.append(c)
    return shown, dropped


def vessel_table(snap: FleetSnapshot, width: int = 120) -> Table:
    """One row per vessel, one heading per column, as wide as ``width``; when it is too narrow
    whole columns go (a caption names them), never part of a cell."""
    shown, dropped = fitting_columns(snap, width)
    table = Table(
        box=box.SIMPLE_HEAD, show_edge=False, pad_edge=False, padding=(0, 0),
        expand=True, caption=("hidden: " + ", ".join(c.heading for c in dropped)) if dropped
        else None, caption_style=DIM, caption_justify="left",
    )  # fmt: skip
    table.add_column("USV", no_wrap=True)
    for c in shown:
        table.add_column(c.heading, no_wrap=True, justify=c.justify)
    alarmed = {a.vessel_id for a in active_alarms(snap) if a.severity == Severity.ALARM}
    for v in snap.vessels:
        table.add_row(name_cell(v, v.vessel_id in alarmed), *(c.cell(v) for c in shown))
    return table


def _event_style(event: str) -> str:
    if any(w in event for w in ALARM_WORDS):
        return ALARM
    return WARN if any(w in event for w in WARN_WORDS) else ""


def events_panel(snap: FleetSnapshot, rows: int = 24) -> Panel:
    """Newest first: what just happened is always in view, older events scroll off the end."""
    lines = [Text(e, style=_event_style(e)) for e in reversed(snap.events[-rows:])]
    body = Group(*lines) if lines else Text("no events yet", style=DIM)
    return Panel(body, title="events", border_style=DIM)


def build_layout() -> Layout:
    layout = Layout(name="root")
    layout.split_column(
        Layout(name="header", size=3),
        Layout(name="vessels", size=9),
        Layout(name="lower", minimum_size=5),
    )
    layout["lower"].split_row(Layout(name="map"), Layout(name="events"))
    return layout


def map_panel(snap: FleetSnapshot, cols: int, rows: int) -> Panel:
    """The map in a panel of ``cols`` x ``rows`` cells, frame included."""
    inner_cols, inner_rows = max(cols - PANEL_FRAME, 4), max(rows - 2, 2)
    return Panel(
        fleet_map(snap, inner_cols, inner_rows),
        title="map (north up)",
        border_style="blue",
        padding=(0, 1),
    )


def update_layout(layout: Layout, snap: FleetSnapshot, width: int, height: int = 40) -> None:
    note = f"  {' | '.join(snap.notes)}" if snap.notes else ""
    inner = width - PANEL_FRAME
    table = vessel_table(snap, inner)
    # the table's height (rows, heading, rule, caption, frame); the map and events take the rest
    vessels_rows = len(snap.vessels) + 4 + (table.caption is not None)
    layout["vessels"].size = vessels_rows
    layout["header"].update(Panel(Text.assemble(header(snap), (note, DIM)), border_style="blue"))
    layout["vessels"].update(Panel(table, title="fleet", border_style="blue"))
    lower_rows = max(height - 3 - vessels_rows, 5)
    map_cols = width * 3 // 5
    layout["map"].size = map_cols
    layout["map"].update(map_panel(snap, map_cols, lower_rows))
    layout["events"].update(events_panel(snap, rows=lower_rows))
