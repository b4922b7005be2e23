"""The bus others can read: every payload carries a Zenoh encoding that names its schema and
version, diagnostics are plain JSON, and ``usvlink bus echo`` prints live samples as JSON lines
(pure decoding here; then a real ``sitl fleet`` run and the real command)."""

from __future__ import annotations

import json
import math
import signal
import struct
import subprocess
import sys
from pathlib import Path

import pytest
from mavhelpers import ROOT, free_port_block

from sitl.synthetic import pair_toml
from usvlink.bus.codec import (
    DIAG_ENCODING,
    OBSTACLES_ENCODING,
    STATE_ENCODING,
    Detection,
    ObstacleReport,
    VesselState,
    encode_diag,
    encode_obstacles,
    encode_state,
)
from usvlink.bus.echo import echo_line

STATE = VesselState(1, 7, 1_767_225_612.5, 3.0, -4.0, 63.43, 10.39, 0.5, 0.25, 0.0, -0.125)
#: docs/fleet.md's layout of a state, as a reader in another language would write it
DOCUMENTED_STATE = struct.Struct("<2sBBHIdddddd3f")


def test_a_state_decodes_by_its_encoding_and_by_the_documented_layout() -> None:
    line = json.loads(echo_line("usv/1/state", STATE_ENCODING, encode_state(STATE)))
    assert line["encoding"] == "application/octet-stream;usvlink.VesselState/2"
    assert line["value"] == STATE._asdict()
    magic, version, kind, *fields = DOCUMENTED_STATE.unpack(encode_state(STATE))
    assert (magic, version, kind) == (b"UV", 2, 1)
    assert tuple(fields) == STATE


def test_obstacles_and_diagnostics_decode_and_diagnostics_are_plain_json() -> None:
    report = ObstacleReport(2, 3, 4.0, (Detection(9, 1.0, 2.0, 0.5, 3.0, 0.25),))
    line = json.loads(echo_line("usv/2/obstacles", OBSTACLES_ENCODING, encode_obstacles(report)))
    assert line["value"]["detections"] == [report.detections[0]._asdict()]
    diag = {"vessel": 2, "link": "OK", "e": [0.5]}
    assert json.loads(encode_diag(diag)) == diag  # json.loads alone reads it
    assert DIAG_ENCODING.startswith("application/json")
    assert json.loads(echo_line("usv/2/diag", DIAG_ENCODING, encode_diag(diag)))["value"] == diag


def test_what_does_not_decode_is_a_line_with_its_error() -> None:
    line = json.loads(echo_line("usv/1/state", STATE_ENCODING, b"\x00" * 5))
    assert line["bytes"] == 5 and "bad magic" in line["error"]
    line = json.loads(echo_line("elsewhere/x", "text/plain", b"hello"))
    assert "no decoder" in line["error"]
    # no encoding (a first-release publisher): the key's last part decides
    assert json.loads(echo_line("usv/1/state", "zenoh/bytes", encode_state(STATE)))["value"]
    assert json.loads(echo_line("usv/1/diag", "", b'{"a": 1}'))["value"] == {"a": 1}
    # a non-finite number in a state is refused by the codec, not printed as NaN
    bad = encode_state(STATE._replace(north_m=math.inf))
    assert "non-finite" in json.loads(echo_line("usv/1/state", STATE_ENCODING, bad))["error"]
    # nor is one in diagnostics: a line with its error, the echo still printing JSON
    line = json.loads(echo_line("usv/1/diag", DIAG_ENCODING, b'{"a": 1e999}'))
    assert "not a finite number" in line["error"]


@pytest.mark.realtime
def test_bus_echo_prints_a_fleet_runs_states_and_diagnostics(tmp_path: Path) -> None:
    base = free_port_block(3)
    config = tmp_path / "pair.toml"
    config.write_text(pair_toml(base, base + 2))
    fleet = subprocess.Popen(
        [sys.executable, "-m", "sitl", "fleet", str(config), "--headless", "--duration", "120",
         "--out", str(tmp_path / "run")],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:

        def echo(key: str, count: int) -> list[dict[str, object]]:
            proc = subprocess.run(
                [sys.executable, "-m", "usvlink", "bus", "echo", key, "--config", str(config),
                 "--count", str(count), "--duration", "60"],
                cwd=ROOT, capture_output=True, text=True, timeout=90,
            )  # fmt: skip
            assert proc.returncode == 0, proc.stderr
            return [json.loads(line) for line in proc.stdout.splitlines()]

        states = echo("usv/1/state", 5)
        assert len(states) == 5
        assert all(s["encoding"] == STATE_ENCODING for s in states)
        values = [s["value"] for s in states]
        assert all(v["vessel_id"] == 1 for v in values)  # type: ignore[index]
        seqs = [v["seq"] for v in values]  # type: ignore[index]
        assert seqs == sorted(seqs) and len(set(seqs)) == 5
        (diag,) = echo("usv/1/diag", 1)
        assert diag["encoding"] == DIAG_ENCODING and "error" not in diag
    finally:
        fleet.send_signal(signal.SIGINT)
        _, err = fleet.communicate(timeout=60)
    assert fleet.returncode == 0, err
