"""The outer loops' gain per control sample, pure: does a tuning suit its sample rate?

Near the middle of a funnel the error transformation eps = 2 atanh(z) has slope 2, so at the
final widths the distance reference u_v answers a distance error with k1 * 4 / (rhoU + rhoL)
per metre (z1 spans rhoU + rhoL) and the heading reference r_v a heading error with
k3 * 2 / rho3 per radian. Held over one sample T, a loop of gain K removes K T of its error per
sample: the forward-Euler pole 1 - K T, which leaves the unit circle at K T = 2.

Measured on Case 2 over the realistic radio (docs/controller.md, "The outer gains and the
sample"), the claims break where the distance loop's K T crosses 2. With the paper's outer
gains k1-k3 scaled by one factor, they break at 20 Hz from 0.9 (K T = 2.25) and hold at 0.8
(2.0); at 10 Hz they break from 0.5 (2.5) and hold at 0.4 (2.0). ``sampling_warnings`` names
every follower whose tuning reaches that bound. ``controller.outer_gain_per_sample_max``, when
set, scales a follower's k1-k3 down by one factor to stay below a chosen K T
(``outer_gain_scale``, which ``usvlink.control.build.follower_params`` applies).
"""

from __future__ import annotations

from collections import Counter, deque
from collections.abc import Sequence
from typing import NamedTuple

from usvlink.mavlink.ardupilot import READ_RADIO_HZ
from usvlink.scenario import Scenario

#: K T at which a forward-Euler loop stops converging
EULER_BOUND = 2.0


class LoopGain(NamedTuple):
    """One outer loop of one follower: its gain's scenario key and its gain per sample."""

    vessel_id: int
    key: str
    loop: str  # "distance" or "heading"
    per_sample: float  # K T, with the gains as the controller uses them (after any scaling)


class _Loops(NamedTuple):
    """One follower's outer loops: K1 and K3 (per second) as its scenario writes the gains,
    and the factor ``controller.outer_gain_per_sample_max`` puts on k1-k3 (1: none)."""

    vessel_id: int
    position: int  # in scenario.vessels
    distance_per_s: float
    heading_per_s: float
    scale: float


def _loops(scenario: Scenario, hold_s: float | None = None) -> list[_Loops]:
    """Every follower's loops, scaled for a hold of ``hold_s`` (default: the control period)."""
    cap = scenario.controller.outer_gain_per_sample_max
    period_s = 1.0 / scenario.controller.control_rate_hz if hold_s is None else hold_s
    out: list[_Loops] = []
    for k, vessel in enumerate(scenario.vessels):
        f = vessel.follower
        if f is None:
            continue
        fs = f.funnels
        distance = f.gains.k_distance * 4.0 / (fs.upper.final + fs.lower.final)
        heading = f.gains.k_heading * 2.0 / fs.heading.final
        worst = max(distance, heading) * period_s
        scale = 1.0 if cap is None or worst <= cap * (1.0 + 1e-9) else cap / worst
        out.append(_Loops(vessel.id, k, distance, heading, scale))
    return out


def outer_gain_scale(scenario: Scenario, vessel_id: int, hold_s: float | None = None) -> float:
    """The factor (at most 1) on a follower's k1, k2 and k3 that keeps its distance and heading
    loops at ``controller.outer_gain_per_sample_max`` per sample; 1 when that is unset or
    already met. One factor for all three keeps the proportion between the distance and
    bearing corrections, which has an edge of its own (docs/controller.md). ``hold_s``: how
    long a command is really held (``StampWindow.hold_s``), when the stream is slower than the
    control rate; default the control period."""
    for loops in _loops(scenario, hold_s):
        if loops.vessel_id == vessel_id:
            return loops.scale
    raise ValueError(f"vessel {vessel_id} is not a follower")


def outer_gains_per_sample(scenario: Scenario, rate_hz: float | None = None) -> list[LoopGain]:
    """K T of every follower's distance and heading loops at the final funnel widths, with the
    gains as the controller uses them, at ``rate_hz`` (default: the scenario's control rate),
    scaled as a companion whose commands are held 1 / ``rate_hz`` scales them."""
    period_s = 1.0 / (scenario.controller.control_rate_hz if rate_hz is None else rate_hz)
    gains: list[LoopGain] = []
    for r in _loops(scenario, None if rate_hz is None else period_s):
        prefix = f"vessel[{r.position}].gains"
        for key, loop, per_s in (
            ("k_distance", "distance", r.distance_per_s),
            ("k_heading", "heading", r.heading_per_s),
        ):
            gains.append(LoopGain(r.vessel_id, f"{prefix}.{key}", loop, r.scale * per_s * period_s))
    return gains


def scaling_notes(scenario: Scenario, vessel_id: int | None = None) -> list[tuple[str, str]]:
    """(key, what was done) for every follower (``vessel_id`` alone, when given) whose outer
    gains ``controller.outer_gain_per_sample_max`` scales down."""
    cap = scenario.controller.outer_gain_per_sample_max
    rate = scenario.controller.control_rate_hz
    return [
        (
            f"vessel[{r.position}].gains",
            f"k_distance, k_bearing and k_heading scaled by {r.scale:.3f}, to {cap:g} of "
            f"the error per {rate:g} Hz sample (controller.outer_gain_per_sample_max)",
        )
        for r in _loops(scenario)
        if r.scale < 1.0 and vessel_id in (None, r.vessel_id)
    ]


def sampling_warnings(
    scenario: Scenario, vessel_id: int | None = None, rate_hz: float | None = None
) -> list[tuple[str, str]]:
    """(key, reason) for every outer loop (of ``vessel_id`` alone, when given) whose gain per
    sample reaches ``EULER_BOUND`` at ``rate_hz`` (default: the scenario's control rate)."""
    rate = scenario.controller.control_rate_hz if rate_hz is None else rate_hz
    return [
        (
            g.key,
            f"the {g.loop} loop corrects {g.per_sample:.2f} of its error per {rate:g} Hz "
            f"sample (at the final funnel width); from {EULER_BOUND:g} on it overshoots more "
            "than it corrects: lower the gain or widen the funnel",
        )
        for g in outer_gains_per_sample(scenario, rate_hz)
        if g.per_sample >= EULER_BOUND - 1e-9 and vessel_id in (None, g.vessel_id)
    ]


def setpoint_rate_warning(scenario: Scenario) -> tuple[str, str] | None:
    """(key, reason) when the companions send setpoints faster than ArduPilot Rover reads them
    (``READ_RADIO_HZ``, ``Rover::read_radio``): only the last before each read acts, from the
    read, so the commands are held for the read's period, not the control period. None at
    or below it."""
    rate = scenario.controller.control_rate_hz
    if rate <= READ_RADIO_HZ * (1.0 + 1e-9):
        return None
    return (
        "controller.control_rate_hz",
        f"setpoints at {rate:g} Hz, but ArduPilot Rover reads its RC input, and with it "
        f"MANUAL_CONTROL, at {READ_RADIO_HZ} Hz (Rover::read_radio): only the last setpoint "
        f"before each read acts, about 1 in {rate / READ_RADIO_HZ:.3g}, and each is held "
        f"{1000.0 / READ_RADIO_HZ:g} ms; a tuning for {rate:g} Hz samples may not hold there",
    )


#: Below this rate (Hz) the setpoints a companion sends once per sample come further apart
#: than half of Rover's default ``RC_FS_TIMEOUT`` (1 s).
RADIO_FAILSAFE_MIN_HZ = 2.0


def radio_failsafe_warning(scenario: Scenario) -> tuple[str, str] | None:
    """(key, reason) when the companions' setpoints, one per sample, come too seldom for
    ArduPilot Rover's radio failsafe (``FS_THR_ENABLE``, ``Rover::radio_failsafe_check``):
    without an RC receiver they are its RC input, and no new one for ``RC_FS_TIMEOUT`` is a
    lost radio. None at or above ``RADIO_FAILSAFE_MIN_HZ``."""
    rate = scenario.controller.control_rate_hz
    if rate >= RADIO_FAILSAFE_MIN_HZ * (1.0 - 1e-9):
        return None
    return (
        "controller.control_rate_hz",
        f"setpoints at {rate:g} Hz, {1.0 / rate:.3g} s apart, but ArduPilot Rover's radio "
        "failsafe (FS_THR_ENABLE) finds its RC input lost when no new setpoint came for "
        "RC_FS_TIMEOUT (1 s by default, 0.5 s at the least; Rover::radio_failsafe_check); "
        f"control at {RADIO_FAILSAFE_MIN_HZ:g} Hz or more",
    )


#: A measured telemetry rate below this fraction of the one asked for is reported.
RATE_SHORT_OF_ASKED = 0.9


def measured_rate_findings(
    scenario: Scenario, vessel_id: int, measured_rate_hz: float
) -> list[str]:
    """What a follower's measured ODOMETRY rate means for its tuning, when it falls short of
    ``controller.control_rate_hz``: the shortfall, and every outer loop that reaches
    ``EULER_BOUND`` at the measured rate but not at the asked one. Empty when the rate is met.

    A real Rover sends no message faster than 0.8 x SCHED_LOOP_RATE, and only at its loop
    ticks (``GCS_MAVLINK::cap_message_interval``, ``GCS_MAVLINK::update_send``): at the
    default 50 Hz loop, ODOMETRY asked for at 50 Hz comes at 40 Hz, 20 and 40 ms apart."""
    asked = scenario.controller.control_rate_hz
    if not measured_rate_hz < RATE_SHORT_OF_ASKED * asked:
        return []
    found = [
        f"ODOMETRY arrives at {measured_rate_hz:.1f} Hz where {asked:g} Hz was asked: the "
        "funnels and inner gains assume the asked rate; the authority limit and any "
        "outer-gain cap follow the stream's hold (on ArduPilot, raise "
        "SCHED_LOOP_RATE to a whole multiple of the rate, at least 1.25 x it, or lower "
        "controller.control_rate_hz)"
    ]
    already = {key for key, _ in sampling_warnings(scenario, vessel_id)}
    found += [
        f"{key}: {why}"
        for key, why in sampling_warnings(scenario, vessel_id, measured_rate_hz)
        if key not in already
    ]
    return found


#: An interval this many times the median one is a gap in a stream, not its rate.
RATE_GAP_FACTOR = 4.0

#: The newest stamps a companion keeps to judge its stream.
RATE_WINDOW = 200
#: A companion judges its stream's rate once it holds this many stamps, and then every this
#: many seconds of telemetry time.
RATE_JUDGED_FROM = 50
RATE_JUDGED_EVERY_S = 1.0


#: The hold is the interval this fraction of a stream's regular intervals do not exceed: an
#: autopilot's loop pattern sets it (20, 20, 20, 40 ms: a quarter at 40), one lost sample in
#: the window does not.
HOLD_QUANTILE = 0.9
#: A hold within this fraction of the control period is the control period (a stamp's
#: microsecond rounding is not a longer hold).
HOLD_TOLERANCE = 0.05
#: A companion judges the hold at every sample once its window holds this many stamps (by the
#: start of a run at any rate from 20 Hz, with the stream asked for a second before).
HOLD_JUDGED_FROM = 20


class StampWindow:
    """The newest ``window`` stamps of a stream in whole microseconds (as ODOMETRY's
    ``time_usec``), kept as counts of their intervals so that a sample costs a few dictionary
    updates, and what they say: the stream's rate and how long it holds each command.

    Both leave gaps out (intervals over ``RATE_GAP_FACTOR`` times the median): a silence does
    not lower the rate, nor lengthen the hold."""

    def __init__(self, window: int = RATE_WINDOW) -> None:
        self._stamps: deque[int] = deque()
        self._window = window
        self._counts: Counter[int] = Counter()
        #: ``_regular``'s answer while the intervals' multiset stays as it was (None: to be
        #: worked out): a regular stream's new interval is the one that leaves the window
        self._kept: tuple[list[int], int] | None = None

    def __len__(self) -> int:
        return len(self._stamps)

    def add(self, stamp_us: int) -> None:
        """The stream's next stamp."""
        stamps, counts = self._stamps, self._counts
        left = came = None
        if len(stamps) == self._window:
            first = stamps.popleft()
            left = stamps[0] - first
            counts[left] -= 1
            if not counts[left]:
                del counts[left]
        if stamps:
            came = stamp_us - stamps[-1]
            counts[came] += 1
        stamps.append(stamp_us)
        if came != left:
            self._kept = None

    def clear(self) -> None:
        self._stamps.clear()
        self._counts.clear()
        self._kept = None

    def _regular(self) -> tuple[list[int], int]:
        """The increasing intervals that are no gap, sorted and distinct, and how many there
        are with their multiplicities; ([], 0) without two increasing stamps."""
        if self._kept is None:
            self._kept = self._worked_out()
        return self._kept

    def _worked_out(self) -> tuple[list[int], int]:
        counts = self._counts
        total = sum(counts.values())
        if not total:
            return [], 0
        steps = sorted(counts)
        median = _nth(steps, counts, total // 2)
        if median <= 0:
            return [], 0
        kept = [d for d in steps if 0 < d <= RATE_GAP_FACTOR * median]
        return kept, sum(counts[d] for d in kept)

    def rate_hz(self) -> float:
        """The mean rate of the regular intervals: a stream sent on an autopilot's loop ticks
        (20, 20, 20, 40 ms) counts at its mean, 40 Hz. 0 without two increasing stamps."""
        kept, n = self._regular()
        return n / (sum(d * self._counts[d] for d in kept) * 1e-6) if n else 0.0

    def hold_s(self, period_s: float) -> float:
        """The hold T the sampled-data authority limit assumes for a control period
        ``period_s``: the ``HOLD_QUANTILE`` of the regular intervals when it is more than
        ``HOLD_TOLERANCE`` longer than ``period_s``; else ``period_s``.

        The limit caps a command at m |e| / T, dead-beat over a hold of T
        (``usvlink.control.formation.authority_limited``). Held twice as long, that command
        removes twice the error: the edge of the dead-beat loop's stability. A Rover at its
        default SCHED_LOOP_RATE of 50 sends ODOMETRY asked for at 50 Hz 20 and 40 ms apart
        (``GCS_MAVLINK::update_send`` on the loop's ticks); with T = 40 ms the cap is dead-beat
        on the long holds and removes half the error on the short ones, which still
        converges."""
        kept, n = self._regular()
        if not n:
            return period_s
        hold = _nth(kept, self._counts, min(n - 1, int(HOLD_QUANTILE * n))) / 1e6
        return hold if hold > period_s * (1.0 + HOLD_TOLERANCE) else period_s


def _nth(steps: Sequence[int], counts: Counter[int], n: int) -> int:
    """The n-th (from 0) of the sorted multiset ``steps`` with multiplicities ``counts``."""
    for d in steps:
        n -= counts[d]
        if n < 0:
            return d
    raise IndexError(n)


def stamp_window(stamps_s: Sequence[float]) -> StampWindow:
    """A ``StampWindow`` of all these sample times (seconds, taken to whole microseconds)."""
    window = StampWindow(max(len(stamps_s), 1))
    for t in stamps_s:
        window.add(round(t * 1e6))
    return window


def streamed_rate_hz(stamps_s: Sequence[float]) -> float:
    """``StampWindow.rate_hz`` of a stream with these sample times."""
    return stamp_window(stamps_s).rate_hz()


def held_period_s(stamps_s: Sequence[float], period_s: float) -> float:
    """``StampWindow.hold_s`` of a stream with these sample times."""
    return stamp_window(stamps_s).hold_s(period_s)
