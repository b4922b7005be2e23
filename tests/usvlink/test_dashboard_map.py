"""The map pane and the layout at the sizes operators use (160x48, 100x30, 80x24): crafted
snapshots rendered on a fixed-size Console, read back cell by cell."""

from __future__ import annotations

from pathlib import Path

import pytest
from dashhelpers import fleet, render, replace_vessel
from rich.console import Console

from usvlink.dashboard.map import (
    LOST,
    OK,
    STYLE_OBSTACLE,
    STYLE_RANGE,
    WARN,
    fleet_map,
    link_style,
    viewport,
)
from usvlink.dashboard.model import FleetSnapshot, MavlinkView, ObstacleMark, alarms

COLS, ROWS = 50, 16
SIZES = [(160, 48), (100, 30), (80, 24)]


def placed(**changes: object) -> FleetSnapshot:
    """The three-vessel fleet with positions, a trail and one obstacle."""
    s = replace_vessel(fleet(), 0, north_m=10.0, east_m=0.0, psi_rad=0.0)
    s = replace_vessel(s, 1, north_m=6.0, east_m=-2.0, psi_rad=0.0)
    s = replace_vessel(s, 2, north_m=6.0, east_m=3.0, psi_rad=0.0)
    trail = tuple((0.5 * k, 0.0) for k in range(21))
    s = FleetSnapshot(
        **{**s.__dict__, "trail": trail, "obstacles": (ObstacleMark(1, 15.0, 1.5, 0.0),)}
    )
    return FleetSnapshot(**{**s.__dict__, **changes})


def cells(snap: FleetSnapshot) -> list[list[tuple[str, str]]]:
    """The map as rows of (character, style)."""
    console = Console(width=COLS, height=ROWS, force_terminal=True, color_system="truecolor")
    rows: list[list[tuple[str, str]]] = []
    for line in console.render_lines(fleet_map(snap, COLS, ROWS), console.options, pad=False):
        row: list[tuple[str, str]] = []
        for seg in line:
            row.extend((ch, str(seg.style or "")) for ch in seg.text)
        rows.append(row)
    return rows


def test_each_vessel_is_drawn_at_the_cell_of_its_position() -> None:
    snap = placed()
    view = viewport(snap, COLS, ROWS)
    grid = cells(snap)
    for v in snap.vessels:
        col, row = view.cell(v.north_m, v.east_m)  # type: ignore[arg-type]
        assert grid[row][col][0] == str(v.vessel_id)
    # north up: the leader, 4 m north of its followers, is drawn above them
    assert view.cell(10.0, 0.0)[1] < view.cell(6.0, -2.0)[1]
    # east right: follower 2 (east of follower 1) is drawn to its right
    assert view.cell(6.0, 3.0)[0] > view.cell(6.0, -2.0)[0]


def test_the_obstacle_its_circle_and_the_radio_ranges_are_drawn() -> None:
    snap = placed()
    view = viewport(snap, COLS, ROWS)
    grid = cells(snap)
    styles = {style for row in grid for _, style in row}
    assert STYLE_OBSTACLE in styles and STYLE_RANGE in styles
    col, row = view.cell(15.0, 1.5)
    assert grid[row][col][1] == STYLE_OBSTACLE  # the obstacle's own dot
    # its R_m circle (1.5 m here) passes 1.5 m east of it
    col, row = view.cell(15.0, 3.0)
    near = [grid[r][c][1] for r in (row - 1, row, row + 1) for c in (col - 1, col, col + 1)]
    assert STYLE_OBSTACLE in near


def test_a_link_near_its_bound_changes_colour() -> None:
    ok = placed()
    near = replace_vessel(ok, 1, distance_m=1.7)  # 0.2 m from R_m = 1.5
    lost = replace_vessel(ok, 1, link="LINK_LOST")
    assert [link_style(s.vessels[1]) for s in (ok, near, lost)] == [OK, WARN, LOST]

    def link_styles(snap: FleetSnapshot) -> set[str]:
        view = viewport(snap, COLS, ROWS)
        col, row = view.cell(8.0, -1.0)  # halfway from follower 1 to the leader
        grid = cells(snap)
        return {grid[r][c][1] for r in (row - 1, row, row + 1) for c in (col - 1, col, col + 1)}

    assert OK in link_styles(ok) and WARN not in link_styles(ok)
    assert WARN in link_styles(near)
    assert LOST in link_styles(lost)


def test_no_positions_yet_says_so() -> None:
    assert "no positions yet" in fleet_map(fleet(), COLS, ROWS).plain


@pytest.mark.parametrize(("width", "height"), SIZES)
def test_every_size_keeps_ids_and_states_whole_and_shows_the_map(width: int, height: int) -> None:
    snap = placed()
    snap = replace_vessel(
        snap, 2, link="LINK_LOST", mavlink=MavlinkView(0.4, 240.0, 0.0, "MANUAL", True, True)
    )
    snap = FleetSnapshot(**{**snap.__dict__, "alarm_count": alarms(snap)})
    text, _ = render(snap, width=width, height=height)
    lines = text.splitlines()
    assert len(lines) == height and max(len(line) for line in lines) <= width
    for whole in ("0 L", "1>0", "2>0", "AUTO", "MANUAL", "LINK LOST", "FAILSAFE", "ARMED"):
        assert whole in text, (width, whole)
    assert "…" not in text  # nothing cut
    assert "map (north up)" in text
    assert f"alarms {alarms(snap)}" in text and alarms(snap) == 2  # link lost, failsafe
    if width < 120:
        assert "hidden:" in text  # whole columns dropped, and said so


def test_a_frame_saves_as_an_svg_picture(tmp_path: Path) -> None:
    from usvlink.dashboard.live import save_svg

    path = tmp_path / "dashboard.svg"
    save_svg(placed(), 100, 30, path)
    svg = path.read_text()
    assert svg.lstrip().startswith("<svg") and "usvlink&#160;dashboard:&#160;paper_case2" in svg
    assert "north" in svg and "LINK" not in svg  # the map's title; a healthy fleet
