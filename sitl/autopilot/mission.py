"""The mission protocol and the stored mission, as ArduPilot keeps them: pure.

``MissionStore`` answers the MAVLink mission microservice for mission type MISSION (0) the way
ArduPilot's ``MissionItemProtocol_Waypoints`` does:

- **upload**: MISSION_COUNT, then the vehicle asks for every item in turn with
  MISSION_REQUEST_INT (asked again after ``REQUEST_RETRY_S`` without an answer; the transfer is
  cancelled after ``UPLOAD_TIMEOUT_S``), then MISSION_ACK ACCEPTED. The new mission replaces the
  old one whole, and only once complete.
- **download**: MISSION_REQUEST_LIST, MISSION_COUNT, then each MISSION_REQUEST_INT (or the
  legacy MISSION_REQUEST) answered with MISSION_ITEM_INT (or MISSION_ITEM).
- **clear** (MISSION_CLEAR_ALL) and **set current** (MISSION_SET_CURRENT, answered with
  MISSION_CURRENT).
- Item 0 is home, as in ArduPilot: a download returns the vehicle's home there, and navigation
  starts at item 1. Fence and rally types are refused (MAV_MISSION_UNSUPPORTED), as are frames
  other than the global ones and MISSION (MAV_MISSION_UNSUPPORTED_FRAME).
"""

from __future__ import annotations

from dataclasses import dataclass

from usvlink.mavlink.codec import MAV

#: A request not answered this long is sent again (ArduPilot: about once a second).
REQUEST_RETRY_S = 0.5
#: An upload silent this long is given up (ArduPilot's upload timeout).
UPLOAD_TIMEOUT_S = 8.0
#: Items a mission may hold (ArduPilot's limit depends on the board's storage).
MAX_ITEMS = 718

GLOBAL_FRAMES = frozenset(
    int(f)
    for f in (
        MAV.MAV_FRAME_GLOBAL,
        MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        MAV.MAV_FRAME_GLOBAL_INT,
        MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        MAV.MAV_FRAME_GLOBAL_TERRAIN_ALT,
        MAV.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    )
)
ACCEPTED_FRAMES = GLOBAL_FRAMES | {int(MAV.MAV_FRAME_MISSION)}
#: Navigation commands the simulated Rover follows; others are stored and skipped.
NAV_WAYPOINT = int(MAV.MAV_CMD_NAV_WAYPOINT)


@dataclass(frozen=True)
class MissionItem:
    """One item as MISSION_ITEM_INT carries it (lat/lon in degrees * 1e7)."""

    command: int
    frame: int
    lat_e7: int
    lon_e7: int
    alt_m: float = 0.0
    params: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    autocontinue: int = 1


@dataclass(frozen=True)
class Send:
    """A mission message for the peer ``(sysid, compid)``: ``kind`` with ``fields``."""

    kind: str  # "count", "request", "item", "item_legacy", "ack", "current", "reached"
    peer: tuple[int, int]
    seq: int = 0
    value: int = 0  # count, ack type, or total
    item: MissionItem | None = None


@dataclass
class _Upload:
    peer: tuple[int, int]
    count: int
    items: list[MissionItem]
    asked_s: float
    last_s: float


class MissionStore:
    """The vehicle's mission (item 0 home) and the transfers that change it."""

    def __init__(self, home: MissionItem) -> None:
        self.items: list[MissionItem] = [home]
        self.current = 1  # the item navigation goes to
        self.version = 0  # changes whenever the mission does
        self._upload: _Upload | None = None

    # ---- what navigation sees -----------------------------------------------------------
    @property
    def count(self) -> int:
        return len(self.items)

    def has_route(self) -> bool:
        """A waypoint after home to go to."""
        return any(it.command == NAV_WAYPOINT for it in self.items[1:])

    def set_home(self, home: MissionItem) -> None:
        self.items[0] = home

    def replace(self, items: list[MissionItem]) -> None:
        """A whole new mission after home (a scenario's, or a finished upload)."""
        self.items = [self.items[0], *items]
        self.current = 1
        self.version += 1

    # ---- the protocol -------------------------------------------------------------------
    def on_count(self, peer: tuple[int, int], count: int, kind: int, t_s: float) -> list[Send]:
        if kind != MAV.MAV_MISSION_TYPE_MISSION:
            return [Send("ack", peer, value=int(MAV.MAV_MISSION_UNSUPPORTED))]
        if count > MAX_ITEMS:
            return [Send("ack", peer, value=int(MAV.MAV_MISSION_NO_SPACE))]
        if count == 0:
            self.replace([])
            return [Send("ack", peer, value=int(MAV.MAV_MISSION_ACCEPTED))]
        self._upload = _Upload(peer, count, [], t_s, t_s)
        return [Send("request", peer, seq=0)]

    def on_item(
        self, peer: tuple[int, int], seq: int, kind: int, item: MissionItem, t_s: float
    ) -> list[Send]:
        up = self._upload
        if kind != MAV.MAV_MISSION_TYPE_MISSION:
            return [Send("ack", peer, value=int(MAV.MAV_MISSION_UNSUPPORTED))]
        if up is None or peer != up.peer:
            return []  # not asked for (ArduPilot ignores it)
        if seq != len(up.items):
            if seq < len(up.items):
                return []  # a repeat of one we have
            return [Send("ack", peer, value=int(MAV.MAV_MISSION_INVALID_SEQUENCE))]
        if item.frame not in ACCEPTED_FRAMES:
            self._upload = None
            return [Send("ack", peer, value=int(MAV.MAV_MISSION_UNSUPPORTED_FRAME))]
        up.items.append(item)
        up.last_s = up.asked_s = t_s
        if len(up.items) < up.count:
            return [Send("request", peer, seq=len(up.items))]
        self._upload = None
        self.replace(up.items[1:])  # item 0 is home: the vehicle keeps its own
        return [Send("ack", peer, value=int(MAV.MAV_MISSION_ACCEPTED))]

    def on_request_list(self, peer: tuple[int, int], kind: int) -> list[Send]:
        if kind != MAV.MAV_MISSION_TYPE_MISSION:
            return [Send("ack", peer, value=int(MAV.MAV_MISSION_UNSUPPORTED))]
        return [Send("count", peer, value=self.count)]

    def on_request(self, peer: tuple[int, int], seq: int, kind: int, legacy: bool) -> list[Send]:
        if kind != MAV.MAV_MISSION_TYPE_MISSION:
            return [Send("ack", peer, value=int(MAV.MAV_MISSION_UNSUPPORTED))]
        if not 0 <= seq < self.count:
            return [Send("ack", peer, value=int(MAV.MAV_MISSION_INVALID_SEQUENCE))]
        return [Send("item_legacy" if legacy else "item", peer, seq=seq, item=self.items[seq])]

    def on_clear(self, peer: tuple[int, int], kind: int) -> list[Send]:
        if kind != MAV.MAV_MISSION_TYPE_MISSION:
            return [Send("ack", peer, value=int(MAV.MAV_MISSION_UNSUPPORTED))]
        self.replace([])
        return [Send("ack", peer, value=int(MAV.MAV_MISSION_ACCEPTED))]

    def on_set_current(self, peer: tuple[int, int], seq: int) -> list[Send]:
        if 0 <= seq < self.count:
            self.current = max(1, seq)
        return [Send("current", peer, seq=self.current, value=self.count)]

    def update(self, t_s: float) -> list[Send]:
        """Ask again for an item not sent; give an upload up after its timeout."""
        up = self._upload
        if up is None:
            return []
        if t_s - up.last_s > UPLOAD_TIMEOUT_S:
            self._upload = None
            return [Send("ack", up.peer, value=int(MAV.MAV_MISSION_OPERATION_CANCELLED))]
        if t_s - up.asked_s > REQUEST_RETRY_S:
            up.asked_s = t_s
            return [Send("request", up.peer, seq=len(up.items))]
        return []

    def advance(self) -> int | None:
        """The current item reached: its seq; navigation goes on to the next one."""
        if self.current >= self.count:
            return None
        reached = self.current
        self.current += 1
        return reached
