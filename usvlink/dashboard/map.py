"""The live map: the fleet from above, north up, drawn in Unicode braille. Pure.

A terminal cell holds a braille character of 2 x 4 dots; a cell is about twice as tall as it is
wide, so a dot is about as tall as it is wide and one scale serves both axes. ``Viewport`` maps
the fleet frame (north, east in metres) onto dots, fitted to what must be seen (the vessels, the
leader's trail, the obstacles and their R_m circles); ``fleet_map`` draws:

- each vessel as its id at its position, with a heading tick;
- the leader's trail, dotted;
- each obstacle with its R_m circle (the obstacle's radius plus the followers' largest R_m);
- each follower's radio range L about it, sparsely dotted;
- a line from each follower to its leader in the colour of its state: ok, near a bound
  (within ``DISTANCE_WARN_M`` of R_m or L, or a funnel margin below ``FUNNEL_WARN``), lost
  (link lost or a bound crossed).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

from rich.text import Text

from usvlink.companion.policy import LinkState
from usvlink.dashboard.model import (
    FleetSnapshot,
    VesselView,
    distance_alarm,
    funnel_alarm,
    near_bound,
)

#: Braille dot bits by (column, row) within a cell (Unicode's 8-dot braille order).
_BITS = ((0x01, 0x02, 0x04, 0x40), (0x08, 0x10, 0x20, 0x80))
BRAILLE = 0x2800
#: The smallest span shown (metres), so a fleet at rest is not drawn at a needle's scale.
MIN_SPAN_M = 8.0
MARGIN = 0.08  # of the span, on each side
HEADING_TICK_M = 1.2
OK, WARN, LOST = "green", "yellow", "bold red"
STYLE_TRAIL = "blue"
STYLE_OBSTACLE = "magenta"
STYLE_RANGE = "dim cyan"
STYLE_VESSEL = "bold white"


@dataclass(frozen=True)
class Viewport:
    """Metres to dots: (north, east) -> (dot column, dot row), north up."""

    north_max_m: float
    east_min_m: float
    metres_per_dot: float
    cols: int  # cells
    rows: int

    @classmethod
    def fit(cls, points: Iterable[tuple[float, float]], cols: int, rows: int) -> Viewport:
        """The smallest square-dotted view that holds every (north, east) point."""
        pts = list(points) or [(0.0, 0.0)]
        n_lo, n_hi = min(p[0] for p in pts), max(p[0] for p in pts)
        e_lo, e_hi = min(p[1] for p in pts), max(p[1] for p in pts)
        n_span, e_span = max(n_hi - n_lo, MIN_SPAN_M), max(e_hi - e_lo, MIN_SPAN_M)
        dots_w, dots_h = 2 * cols, 4 * rows
        scale = max(e_span / dots_w, n_span / dots_h) * (1.0 + 2.0 * MARGIN)
        n_mid, e_mid = (n_lo + n_hi) / 2.0, (e_lo + e_hi) / 2.0
        return cls(n_mid + scale * dots_h / 2.0, e_mid - scale * dots_w / 2.0, scale, cols, rows)

    def dot(self, north_m: float, east_m: float) -> tuple[int, int]:
        x = math.floor((east_m - self.east_min_m) / self.metres_per_dot)
        y = math.floor((self.north_max_m - north_m) / self.metres_per_dot)
        return x, y

    def cell(self, north_m: float, east_m: float) -> tuple[int, int]:
        """(column, row) of the terminal cell a point falls in."""
        x, y = self.dot(north_m, east_m)
        return x // 2, y // 4


class Canvas:
    """Braille dots with a style per cell, and text laid over cells."""

    def __init__(self, cols: int, rows: int) -> None:
        self.cols, self.rows = cols, rows
        self.bits = [[0] * cols for _ in range(rows)]
        self.styles: list[list[str]] = [[""] * cols for _ in range(rows)]
        self.labels: dict[tuple[int, int], tuple[str, str]] = {}

    def dot(self, x: int, y: int, style: str) -> None:
        col, row = x // 2, y // 4
        if 0 <= col < self.cols and 0 <= row < self.rows and x >= 0 and y >= 0:
            self.bits[row][col] |= _BITS[x % 2][y % 4]
            self.styles[row][col] = style

    def line(self, a: tuple[int, int], b: tuple[int, int], style: str, every: int = 1) -> None:
        steps = max(abs(b[0] - a[0]), abs(b[1] - a[1]), 1)
        for k in range(0, steps + 1, every):
            self.dot(
                round(a[0] + (b[0] - a[0]) * k / steps),
                round(a[1] + (b[1] - a[1]) * k / steps),
                style,
            )

    def circle(self, centre: tuple[int, int], radius: float, style: str, every: int = 1) -> None:
        n = max(int(2.0 * math.pi * radius), 8)
        for k in range(0, n, every):
            a = 2.0 * math.pi * k / n
            self.dot(
                round(centre[0] + radius * math.sin(a)),
                round(centre[1] - radius * math.cos(a)),
                style,
            )

    def label(self, col: int, row: int, text: str, style: str) -> None:
        for k, ch in enumerate(text):
            if 0 <= col + k < self.cols and 0 <= row < self.rows:
                self.labels[(col + k, row)] = (ch, style)

    def render(self) -> Text:
        out = Text()
        for row in range(self.rows):
            for col in range(self.cols):
                if (col, row) in self.labels:
                    ch, style = self.labels[(col, row)]
                    out.append(ch, style=style)
                elif self.bits[row][col]:
                    out.append(chr(BRAILLE + self.bits[row][col]), style=self.styles[row][col])
                else:
                    out.append(" ")
            if row < self.rows - 1:
                out.append("\n")
        return out


def link_style(v: VesselView) -> str:
    """A follower's link to its leader: lost, near a bound, or ok."""
    if v.link == LinkState.LOST or distance_alarm(v):
        return LOST
    return WARN if near_bound(v) or funnel_alarm(v) else OK


def _placed(snap: FleetSnapshot) -> dict[int, VesselView]:
    return {v.vessel_id: v for v in snap.vessels if v.north_m is not None}


def viewport(snap: FleetSnapshot, cols: int, rows: int) -> Viewport:
    """What the map must hold: the vessels, the leader's trail, the obstacles' R_m circles."""
    reach = max((v.min_separation_m or 0.0 for v in snap.vessels), default=0.0)
    points: list[tuple[float, float]] = []
    for v in _placed(snap).values():
        points.append((v.north_m, v.east_m))  # type: ignore[arg-type]
    points.extend(snap.trail)
    for o in snap.obstacles:
        r = o.radius_m + reach
        points += [(o.north_m - r, o.east_m - r), (o.north_m + r, o.east_m + r)]
    return Viewport.fit(points, cols, rows)


def fleet_map(snap: FleetSnapshot, cols: int, rows: int) -> Text:
    """The map as ``rows`` lines of ``cols`` cells."""
    canvas = Canvas(cols, rows)
    placed = _placed(snap)
    if not placed:
        canvas.label(0, 0, "no positions yet", "dim")
        return canvas.render()
    view = viewport(snap, cols, rows)
    per_dot = view.metres_per_dot
    reach = max((v.min_separation_m or 0.0 for v in snap.vessels), default=0.0)
    for v in placed.values():  # the faintest first: what is drawn later shows on top
        if v.comm_range_m is not None:
            centre = view.dot(v.north_m, v.east_m)  # type: ignore[arg-type]
            canvas.circle(centre, v.comm_range_m / per_dot, STYLE_RANGE, every=3)
    for o in snap.obstacles:
        centre = view.dot(o.north_m, o.east_m)
        canvas.circle(centre, (o.radius_m + reach) / per_dot, STYLE_OBSTACLE)
        canvas.dot(*centre, STYLE_OBSTACLE)
    for k in range(1, len(snap.trail)):
        canvas.line(view.dot(*snap.trail[k - 1]), view.dot(*snap.trail[k]), STYLE_TRAIL, every=2)
    for v in placed.values():
        lead = placed.get(v.leader_id) if v.leader_id is not None else None
        if lead is not None:
            a = view.dot(v.north_m, v.east_m)  # type: ignore[arg-type]
            b = view.dot(lead.north_m, lead.east_m)  # type: ignore[arg-type]
            canvas.line(a, b, link_style(v))
    for v in placed.values():
        n, e, psi = v.north_m, v.east_m, v.psi_rad or 0.0
        assert n is not None and e is not None
        tip = (n + HEADING_TICK_M * math.cos(psi), e + HEADING_TICK_M * math.sin(psi))
        canvas.line(view.dot(n, e), view.dot(*tip), STYLE_VESSEL)
    for v in placed.values():
        col, row = view.cell(v.north_m, v.east_m)  # type: ignore[arg-type]
        canvas.label(col, row, str(v.vessel_id), STYLE_VESSEL)
    scale = f"{per_dot * 2 * min(cols, 10):.3g} m"
    canvas.label(0, rows - 1, f"|{'-' * (min(cols, 10) - 2)}| {scale}  N^", "dim")
    return canvas.render()
