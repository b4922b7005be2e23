"""The radio's model: delivered fraction, burst lengths, delays and broadcast rate match their
configuration within sampling error, the same in both engines."""

from __future__ import annotations

import math
from itertools import pairwise

import numpy as np
import pytest

from sitl.comms import BroadcastClock, Channel, LinkModel, newest_delivered
from sitl.radio import Radio

N = 20_000


def outcomes(model: LinkModel, n: int = N) -> tuple[np.ndarray, np.ndarray]:
    """(lost?, delay) of n broadcasts 10 ms apart on one link."""
    ch = Channel(model, 0, 1)
    lost, delay = [], []
    for k in range(n):
        at = ch.transmit(k * 0.01)
        lost.append(at is None)
        delay.append(math.nan if at is None else at - k * 0.01)
    return np.array(lost), np.array(delay)


def bursts(lost: np.ndarray) -> list[int]:
    runs, run = [], 0
    for x in lost:
        if x:
            run += 1
        elif run:
            runs.append(run)
            run = 0
    return runs


@pytest.mark.parametrize(("loss", "burst"), [(0.1, None), (0.4, None), (0.2, 3.0), (0.4, 5.0)])
def test_delivered_fraction_and_burst_lengths(loss: float, burst: float | None) -> None:
    lost, _ = outcomes(LinkModel(loss_probability=loss, mean_burst=burst, seed=4))
    mean_burst = 1.0 / (1.0 - loss) if burst is None else burst
    # a Markov chain's fraction converges more slowly than Bernoulli's (about 2 b - 1 times
    # the variance for bursts of mean b); 5 standard errors of that
    se = math.sqrt(loss * (1 - loss) * (2 * mean_burst - 1) / N)
    assert lost.mean() == pytest.approx(loss, abs=5 * se)
    assert np.mean(bursts(lost)) == pytest.approx(mean_burst, rel=0.1)
    after = lost[1:][lost[:-1]].mean()  # the chance a loss follows a loss
    if burst is None:
        assert after == pytest.approx(loss, abs=0.03)  # independent
    else:
        assert after == pytest.approx(1 - 1 / burst, abs=0.03)


def test_delays_are_latency_plus_jitter_never_negative() -> None:
    _, delay = outcomes(LinkModel(latency_s=0.1, jitter_s=0.03, seed=2))
    assert np.nanmean(delay) == pytest.approx(0.1, abs=0.002)
    assert np.nanstd(delay) == pytest.approx(0.03, rel=0.05)
    _, close = outcomes(LinkModel(latency_s=0.01, jitter_s=0.03, seed=2))
    assert np.nanmin(close) >= 0.0


def test_jitter_reorders_and_the_receiver_keeps_the_newest() -> None:
    model = LinkModel(latency_s=0.1, jitter_s=0.03, seed=9)
    times = np.arange(0, 20.0, 0.02)
    newest = newest_delivered(model, 0, 1, times)
    assert (np.diff(newest[newest >= 0]) >= 0).all()  # never steps back
    ch = Channel(model, 0, 1)
    arrivals = [ch.transmit(float(t)) for t in times]
    assert any(b is not None and a is not None and b < a for a, b in pairwise(arrivals))
    age = times - times[np.maximum(newest, 0)]
    assert np.median(age[times > 1.0]) == pytest.approx(0.1, abs=0.025)


def test_broadcast_rate_apart_from_the_control_rate() -> None:
    clock = BroadcastClock(10.0)
    sent = [k for k in range(2000) if clock.due(k / 200.0)]  # states at 200 Hz
    assert len(sent) == 100  # 10 Hz over 10 s
    assert set(np.diff(sent)) == {20}


def test_both_engines_deliver_the_same_broadcasts() -> None:
    model = LinkModel(latency_s=0.05, jitter_s=0.01, loss_probability=0.2, mean_burst=3.0,
                      state_rate_hz=10.0, seed=7)  # fmt: skip
    times = np.arange(0, 30.0, 1 / 50.0)
    offline = newest_delivered(model, 0, 1, times)
    radio = Radio(100.0, model)
    positions = np.array([[0.0, 0.0], [1.0, 0.0]])
    held = -1
    networked = []
    for k, t in enumerate(times):
        radio.offer(0, "s", k.to_bytes(4, "little"), float(t), positions)
        for d in radio.due(float(t)):
            held = max(held, int.from_bytes(d.payload, "little"))
        networked.append(held)
    assert np.array_equal(offline, np.array(networked))
    link = radio.links
    assert link[0, 1, "delivered"] + link[0, 1, "lost"] == 300  # 10 Hz over 30 s
