"""Telemetry scheduling on simulated time: one rate table per (vessel, link)."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import numpy.typing as npt

from sitl.autopilot.params import SPECS
from sitl.clock import SAME_INSTANT_S, Ticks
from usvlink.mavlink.codec import MAV

#: Telemetry an autopilot can stream, by MAVLink message name.
TELEMETRY_MESSAGES = (
    "HEARTBEAT",
    "SYS_STATUS",
    "GLOBAL_POSITION_INT",
    "LOCAL_POSITION_NED",
    "ATTITUDE",
    "ODOMETRY",
    "VFR_HUD",
    "HOME_POSITION",
    "GPS_GLOBAL_ORIGIN",
    "SYSTEM_TIME",
    "MISSION_CURRENT",
    "RC_CHANNELS",
)
#: ArduPilot-like defaults on a vessel's own link, and on the fleet GCS stream.
DEFAULT_RATES_HZ = dict(
    zip(TELEMETRY_MESSAGES, (1, 1, 10, 10, 10, 0, 4, 0.2, 0.2, 1, 1, 0), strict=True)
)
DEFAULT_GCS_RATES_HZ = dict(
    zip(TELEMETRY_MESSAGES, (1, 1, 5, 0, 5, 0, 2, 0.2, 0.2, 0.5, 1, 0), strict=True)
)
#: ArduPilot's REQUEST_DATA_STREAM groups, restricted to what we stream.
DATA_STREAMS: dict[int, tuple[str, ...]] = {
    int(MAV.MAV_DATA_STREAM_EXTENDED_STATUS): ("SYS_STATUS", "MISSION_CURRENT"),
    int(MAV.MAV_DATA_STREAM_POSITION): ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"),
    # Rover's STREAM_RC_CHANNELS also has SERVO_OUTPUT_RAW, not simulated
    int(MAV.MAV_DATA_STREAM_RC_CHANNELS): ("RC_CHANNELS",),
    int(MAV.MAV_DATA_STREAM_EXTRA1): ("ATTITUDE",),
    int(MAV.MAV_DATA_STREAM_EXTRA2): ("VFR_HUD",),
    int(MAV.MAV_DATA_STREAM_EXTRA3): ("SYSTEM_TIME",),
}
DATA_STREAMS[int(MAV.MAV_DATA_STREAM_ALL)] = tuple(
    name for names in DATA_STREAMS.values() for name in names
)


#: ArduPilot's deferred messages among ours: a request restarts their schedule from now
_RESTARTED = frozenset({"HEARTBEAT"})


class RateTable:
    """When each telemetry message is next due, in simulated seconds.

    Each message's schedule is a ``sitl.clock.Ticks``, not a running sum of intervals (which
    drifts: ArduPilot keeps its buckets in whole milliseconds,
    ``GCS_MAVLINK::find_next_bucket_to_send``, which cannot); ``_next`` caches its next
    instant for the hot ``due``."""

    def __init__(
        self, rates_hz: dict[str, float], t0_s: float = 0.0, loop_rate_hz: int | None = None
    ) -> None:
        """``loop_rate_hz``: the autopilot's main loop (SCHED_LOOP_RATE), which caps every
        interval and puts every send on a loop tick; None: sends at the exact intervals."""
        self._loop = None if loop_rate_hz is None else LoopClock(loop_rate_hz, t0_s)
        self._default = {name: _interval(rates_hz.get(name, 0.0)) for name in TELEMETRY_MESSAGES}
        self.interval_s = dict(self._default)
        self._next = {name: t0_s for name in TELEMETRY_MESSAGES}
        self._ticks = {
            name: Ticks(self._sent_interval(self.interval_s[name]), t0_s)
            for name in TELEMETRY_MESSAGES
        }
        self._active: list[str] = []
        self._earliest = t0_s
        self._refresh()

    def _sent_interval(self, interval_s: float) -> float:
        return interval_s if self._loop is None else self._loop.cap(interval_s)

    def _send_s(self, due_s: float) -> float:
        return due_s if self._loop is None else self._loop.tick_at_or_after(due_s)

    def _refresh(self) -> None:
        self._active = [n for n, i in self.interval_s.items() if math.isfinite(i)]
        self._earliest = min((self._next[n] for n in self._active), default=math.inf)

    def next_due_s(self) -> float:
        return self._earliest

    def due(self, t_s: float) -> list[str]:
        """Messages due at t_s; each is rescheduled one interval on (no bursts to catch up)."""
        if t_s + SAME_INSTANT_S < self._earliest:  # the same tolerance as each name's below
            return []
        out = []
        nxt_all = self._next
        earliest = math.inf
        for name in self._active:
            nxt = nxt_all[name]
            if nxt <= t_s + SAME_INSTANT_S:
                out.append(name)
                ticks = self._ticks[name]
                nxt = ticks.advance()
                if nxt <= t_s:  # after a gap: one interval from now
                    nxt = ticks.restart(t_s)
                nxt = nxt_all[name] = self._send_s(nxt)
            if nxt < earliest:
                earliest = nxt
        self._earliest = earliest
        return out

    def set_interval(self, name: str, interval_s: float | None, t_s: float) -> None:
        """None restores the default; inf stops the message.

        As ArduPilot's ``GCS_MAVLINK::set_ap_message_interval``: a message asked for at the
        interval it already streams at keeps its schedule ("don't need to move it": its
        bucket's last send time stays), so a companion that repeats its request does not
        shift its telemetry; a new interval starts one interval from now. HEARTBEAT, one of
        ArduPilot's deferred messages, restarts from now either way."""
        interval = self._default[name] if interval_s is None else interval_s
        current = self.interval_s[name]
        if name not in _RESTARTED and math.isfinite(current) and abs(interval - current) < 1e-9:
            return
        self.interval_s[name] = interval
        if math.isfinite(interval):
            ticks = self._ticks[name] = Ticks(self._sent_interval(interval))
            self._next[name] = self._send_s(ticks.restart(t_s))
        self._refresh()

    def request_stream(self, stream_id: int, rate_hz: float, start: bool, t_s: float) -> None:
        for name in DATA_STREAMS.get(stream_id, ()):
            self.set_interval(name, _interval(rate_hz) if start else math.inf, t_s)

    def rate_hz(self, name: str) -> float:
        """The rate asked for (what SRn_ keeps), before the loop's cap."""
        interval = self.interval_s[name]
        return 0.0 if not math.isfinite(interval) else 1.0 / interval


class LoopClock:
    """ArduPilot's main loop as telemetry sees it (``AP_Scheduler``, ``GCS_MAVLINK``).

    - ``GCS_MAVLINK::update_send`` runs once per loop tick, so a message goes out at the first
      tick at or after it is due. Its due times keep a regular clock (``last_sent_ms +=
      interval_ms``; reset to now only when more than an interval behind), as ``Ticks`` does.
    - ``GCS_MAVLINK::cap_message_interval``: no message faster than 0.8 x the loop rate. An
      interval with ``interval_ms * 800 < loop period (us)`` becomes ``loop period / 800`` ms,
      the loop period being ``1000000 / SCHED_LOOP_RATE`` us in whole microseconds.

    Rover's loop runs at 50 Hz by default (``SCHEDULER_DEFAULT_LOOP_RATE``): ODOMETRY asked for
    at 50 Hz is then sent every 25 ms on 20 ms ticks, 40 Hz with intervals of 20 and 40 ms."""

    __slots__ = ("anchor_s", "period_s", "period_us", "rate_hz")

    def __init__(self, loop_rate_hz: int, anchor_s: float = 0.0) -> None:
        self.rate_hz = int(loop_rate_hz)
        self.period_us = 1_000_000 // self.rate_hz
        self.period_s = self.period_us * 1e-6
        self.anchor_s = anchor_s

    def cap(self, interval_s: float) -> float:
        if not math.isfinite(interval_s) or interval_s * 1e3 * 800 >= self.period_us - 1e-6:
            return interval_s
        return int(self.period_us / 800.0) * 1e-3

    def tick_at_or_after(self, t_s: float) -> float:
        """The first loop tick at or after ``t_s`` (``t_s`` itself when it is on one)."""
        k = math.ceil((t_s - self.anchor_s - SAME_INSTANT_S) / self.period_s)
        tick = self.anchor_s + k * self.period_s
        return t_s if abs(tick - t_s) <= SAME_INSTANT_S else tick

    def ticks_at_or_after(self, t_s: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """``tick_at_or_after`` of every element, in the same floating-point operations."""
        k = np.ceil((t_s - self.anchor_s - SAME_INSTANT_S) / self.period_s)
        tick = self.anchor_s + k * self.period_s
        return np.where(np.abs(tick - t_s) <= SAME_INSTANT_S, t_s, tick)


def autopilot_loop(params: Mapping[str, float]) -> LoopClock:
    """The main loop of an autopilot with this parameter file (SCHED_LOOP_RATE)."""
    spec = SPECS["SCHED_LOOP_RATE"]
    return LoopClock(int(params.get(spec.name, spec.default)))


def loop_pattern(loop: LoopClock, rate_hz: float) -> str | None:
    """How ``loop`` sends a message asked for at ``rate_hz``: None, at that rate evenly;
    ``"uneven"``, capped or between ticks, with the ticks on the grid of ``rate_hz`` (the
    offline engine samples on that grid, ``sitl.offline.telemetry_samples``); ``"off-grid"``,
    with ticks between that grid's instants (it samples on its physics steps,
    ``World.offline_grid_hz``)."""
    period_s = 1.0 / rate_hz
    interval = loop.cap(period_s)
    per_tick = interval / loop.period_s
    if interval <= period_s + SAME_INSTANT_S and abs(per_tick - round(per_tick)) < 1e-6:
        return None
    grid = loop.period_s / period_s
    return "uneven" if abs(grid - round(grid)) < 1e-6 else "off-grid"


def _interval(rate_hz: float) -> float:
    return math.inf if rate_hz <= 0.0 else 1.0 / rate_hz
