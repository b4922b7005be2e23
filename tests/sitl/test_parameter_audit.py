"""A follower's companion reads its autopilot's parameters over MAVLink (PARAM_REQUEST_READ)
and names those that change its setpoints: real processes, real sockets, the paper's pair in
lockstep."""

from __future__ import annotations

from pathlib import Path

import pytest
from mavhelpers import pair_fleet_run

from usvlink.companion.autopilot_params import AUDITED, CHANNEL_RANGES

#: the follower of the paper's pair (``sitl.synthetic.pair_toml``)
FOLLOWER = "1"


def test_the_fleet_file_passes_and_firmware_defaults_are_named(tmp_path: Path) -> None:
    for name in ("shipped", "left"):
        (tmp_path / name).mkdir()
    shipped = pair_fleet_run(tmp_path / "shipped", seconds=4.0)["controllers"][FOLLOWER]
    # every one read, and the channels' ranges for the read-back
    assert sorted(shipped["autopilot_params"]) == sorted((*AUDITED, *CHANNEL_RANGES))
    assert shipped["autopilot_param_findings"] == []
    parm = tmp_path / "defaults.parm"
    # a skid-steering boat at the firmware's steer type, slew and override time, with a
    # thruster dead band and a reversal delay set in its motors' output stage
    parm.write_text(
        "MOT_SLEWRATE 100\nPILOT_STEER_TYPE 0\nRC_OVERRIDE_TIME 3\n"
        "SERVO1_FUNCTION 73\nSERVO3_FUNCTION 74\nMOT_THR_MIN 5\nMOT_REV_DELAY 0.3\n"
    )
    left = pair_fleet_run(tmp_path / "left", "--params", str(parm), seconds=4.0)
    found = left["controllers"][FOLLOWER]["autopilot_param_findings"]
    assert [f.split()[0] for f in found] == [
        "RC_OVERRIDE_TIME",
        "MOT_SLEWRATE",
        "PILOT_STEER_TYPE",
        "MOT_THR_MIN",
        "MOT_REV_DELAY",
    ]
    read = left["controllers"][FOLLOWER]["autopilot_params"]
    assert read["MOT_SLEWRATE"] == 100.0
    assert read["MOT_REV_DELAY"] == pytest.approx(0.3)  # PARAM_VALUE carries a float32
