"""The simulated radio and obstacle sensors: range, latency, seeded loss, detections."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.comms import LinkModel
from sitl.radio import Radio
from sitl.scenario import Obstacle
from sitl.sensors import detections


def test_radio_delivers_only_within_range_after_latency() -> None:
    radio = Radio(10.0, LinkModel(latency_s=0.05))
    positions = np.array([[0.0, 0.0], [0.0, 9.9], [0.0, 10.0], [5.0, 5.0]])
    radio.offer(0, "usv/0/state", b"p", 1.0, positions)
    assert radio.due(1.049) == []
    got = radio.due(1.05)
    assert sorted(d.receiver for d in got) == [1, 3]  # 10.0 m away is out of range
    assert radio.out_of_range == 1 and radio.delivered == 2


def test_radio_loss_is_seeded_and_about_right() -> None:
    def run(seed: int) -> list[int]:
        radio = Radio(10.0, LinkModel(loss_probability=0.3, seed=seed))
        positions = np.array([[0.0, 0.0], [1.0, 0.0]])
        for k in range(2000):
            radio.offer(0, "k", b"", k * 0.01, positions)
        return [d.order for d in radio.due(1e9)]

    a, b = run(5), run(5)
    assert a == b
    assert run(6) != a
    assert len(a) / 2000 == pytest.approx(0.7, abs=0.04)


def test_obstacle_sensor_range_and_bearing() -> None:
    obs = (
        Obstacle(id=1, north_m=15.0, east_m=1.46, radius_m=0.0),
        Obstacle(id=2, north_m=100.0, east_m=0.0, radius_m=0.0),
    )
    found = detections(10.0, 1.46, 0.0, obs, 30.0)
    assert [d.obstacle_id for d in found] == [1]
    assert found[0].range_m == pytest.approx(5.0)
    assert found[0].bearing_rad == pytest.approx(0.0)
    assert detections(10.0, 1.46, math.pi / 2, obs, 30.0)[0].bearing_rad == pytest.approx(
        -math.pi / 2
    )
