"""How a companion judges its own telemetry, sample by sample, on a real link and bus session.

Samples are handed to the companion as its loop hands them (``_on_odometry`` with the wall time
of arrival), so that the wall time is the test's to choose. A vessel that really spins faster
than the limits put on neighbours is still the vessel's own measurement, and a run of refused
samples must not make the next good one look like a jumped clock: either once set off a false
"clock restarted", which reset the controller in the middle of a manoeuvre (seen under load in
bench/adversary.py: four false restarts, a vessel 0.07 m from an obstacle).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from mavhelpers import free_port_block
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from usvlink.bus.session import BusConfig, open_session
from usvlink.companion.loop import Companion
from usvlink.mavlink.link import AutopilotLink
from usvlink.scenario import load_scenario

RATE_HZ = 200.0
_MAV = mavlink2.MAVLink(None, srcSystem=2, srcComponent=1)


def odometry(t_s: float, x_m: float = 0.0, yaw_rate: float = 0.0) -> Any:
    q = [1.0, 0.0, 0.0, 0.0]
    msg = _MAV.odometry_encode(
        round(t_s * 1e6), mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_BODY_FRD,
        x_m, 0.0, 0.0, q, 0.3, 0.0, 0.0, 0.0, 0.0, yaw_rate,
        [math.nan] * 21, [math.nan] * 21, 0, 0, 100,
    )  # fmt: skip
    return msg


@pytest.fixture
def companion(case2_path: Path) -> Iterator[Companion]:
    scenario = load_scenario(case2_path)
    mav_port = free_port_block(2)
    zenoh_port = mav_port + 1
    bus = BusConfig(mode="peer", connect=(), listen=(f"tcp/127.0.0.1:{zenoh_port}",))
    with (
        AutopilotLink(f"udpout:127.0.0.1:{mav_port}", 2, 191, 2) as link,
        open_session(bus) as session,
        Companion(scenario, 1, link, session, "") as c,
    ):
        c._on_origin(_MAV.gps_global_origin_encode(634305000, 103951000, 0))
        c._on_system_time(_MAV.system_time_encode(1_798_761_600_000_000, 0))  # UTC at boot
        yield c


def feed(c: Companion, t0_s: float, seconds: float, **kw: float) -> float:
    """Samples at the telemetry rate from ``t0_s``, arriving on time; the next sample time."""
    n = round(seconds * RATE_HZ)
    for k in range(n):
        t = t0_s + k / RATE_HZ
        c._on_odometry(odometry(t, **kw), 1000.0 + t)
    return t0_s + n / RATE_HZ


def test_a_vessel_spinning_beyond_the_neighbour_limits_is_still_believed(
    companion: Companion,
) -> None:
    limit = companion.cc.max_yaw_rate_radps
    t = feed(companion, 1.0, 0.5)
    t = feed(companion, t, 1.5, yaw_rate=2.6 * limit)
    assert companion.last_sample_s == pytest.approx(t - 1 / RATE_HZ)
    assert companion.clock_restarts == 0
    assert sum(companion.telemetry_rejected.values()) == 0


def test_refused_samples_do_not_make_the_next_good_one_a_clock_jump(
    companion: Companion,
) -> None:
    t = feed(companion, 1.0, 0.5)
    t = feed(companion, t, 1.5, x_m=math.nan)  # 1.5 s of refused samples
    assert companion.telemetry_rejected["non_finite"] == 300
    t = feed(companion, t, 0.5)
    assert companion.clock_restarts == 0
    assert companion.telemetry_rejected["jump"] == 0
    assert companion.last_sample_s == pytest.approx(t - 1 / RATE_HZ)


def test_a_real_restart_is_still_detected(companion: Companion) -> None:
    feed(companion, 30.0, 0.5)
    # the autopilot rebooted: its clock starts again near zero, at the same wall time
    for k in range(5):
        companion._on_odometry(odometry(0.5 + k / RATE_HZ), 1000.0 + 30.5 + k / RATE_HZ)
    assert companion.clock_restarts == 1


def test_the_age_of_the_leader_state_used_is_kept_over_the_whole_run() -> None:
    from usvlink.numeric import AgeHistogram

    h = AgeHistogram()
    assert h.summary_ms() is None
    for k in range(100_000):  # far more than any window
        h.add(0.160 if k % 1000 else 0.850)  # 0.1 % at 850 ms
    h.add(1.0)
    s = h.summary_ms()
    assert s is not None
    assert s["p50"] == 160.0 and s["p99"] == 160.0 and s["max"] == pytest.approx(1000.0)
    assert s["samples"] == 100_001
    h.add(12.0)  # beyond the last bin: counted there, the maximum exact
    assert h.summary_ms()["max"] == pytest.approx(12_000.0)  # type: ignore[index]


def test_the_quantiles_over_the_bins_filled_are_those_over_every_bin() -> None:
    """The quantiles add up the bins only as far as the highest filled: the same bins as the
    sum over all ten thousand, whatever the ages (the last bin and ages past it included)."""
    import numpy as np

    from usvlink.numeric import AgeHistogram

    rng = np.random.default_rng(5)
    for scale_s in (0.004, 0.2, 3.0, 40.0):
        h = AgeHistogram()
        for age in rng.exponential(scale_s, 3000):
            h.add(float(age))
            if rng.random() < 0.05:
                whole = np.cumsum(h.counts)
                qs = (0.5, 0.99, 1.0)
                assert h.quantiles_ms(*qs) == [float(np.searchsorted(whole, q * h.n)) for q in qs]
        s = h.summary_ms()
        assert s is not None
        whole = np.cumsum(h.counts)
        assert s["p50"] == float(np.searchsorted(whole, 0.5 * h.n))
        assert s["p99"] == float(np.searchsorted(whole, 0.99 * h.n))


def test_an_age_from_microsecond_stamps_is_binned_on_its_millisecond() -> None:
    """32.535 s - 32.530 s is 4.99999999999545 ms in floating point: the 5 ms bin, as every
    other sample one period old (a floor put half of them in the 4 ms bin, and the summary's
    p50 said 4 ms for a one-sample, 5 ms age)."""
    from usvlink.numeric import AgeHistogram

    h = AgeHistogram()
    for k in range(1000, 9000):
        h.add(k * 5000 * 1e-6 - (k - 1) * 5000 * 1e-6)
    h.add(0.0049)  # a real 4.9 ms age stays below the 5 ms edge
    s = h.summary_ms()
    assert s is not None and s["p50"] == 5.0 and s["p99"] == 5.0
    assert h.count_by_ms() == {"4": 1, "5": 8000}


def test_parameter_values_are_judged_and_a_fix_clears_the_finding(companion: Companion) -> None:
    """PARAM_VALUE, answered or broadcast after a ground station set it: one of ours is kept and
    judged, a value that is not a number is counted and dropped, anybody else's is ignored."""

    def value(name: str, x: float) -> Any:
        return _MAV.param_value_encode(name.encode(), x, mavlink2.MAV_PARAM_TYPE_INT16, 9, 0)

    def parse(msg: Any) -> Any:
        parser = mavlink2.MAVLink(None)
        return parser.parse_char(msg.pack(_MAV))

    companion._on_parameter(parse(value("MOT_SLEWRATE", 100.0)))
    assert [f.split()[0] for f in companion.param_findings] == ["MOT_SLEWRATE"]
    companion._on_parameter(parse(value("PILOT_STEER_TYPE", math.nan)))
    companion._on_parameter(parse(value("SERVO2_FUNCTION", 73.0)))  # not ours
    assert companion.telemetry_rejected["parameter"] == 1
    assert sorted(companion.autopilot_params) == ["MOT_SLEWRATE"]
    companion._on_parameter(parse(value("MOT_SLEWRATE", 0.0)))  # set right from the GCS
    assert companion.param_findings == [] and companion.autopilot_params["MOT_SLEWRATE"] == 0.0
