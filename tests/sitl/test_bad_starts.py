"""Every bad start is one error line on stderr and exit 2, leaving no half-written run
directory. The scenario's notes and warnings (``sitl.cli.warn_sampling``: a 200 Hz file is
told that Rover reads its setpoints at 50 Hz) may come before it, each one line."""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path

from mavhelpers import ROOT, free_port_block

from sitl.synthetic import pair_toml


def run(*args: str, timeout_s: float = 120.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout_s
    )


def one_error_line(proc: subprocess.CompletedProcess[str], prog: str) -> str:
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    lines = [line for line in lines if not line.startswith(("note: ", "warning: "))]
    assert len(lines) == 1 and lines[0].startswith(f"{prog}: error: "), proc.stderr
    assert "Traceback" not in proc.stderr
    return lines[0]


def test_an_unwritable_run_directory(tmp_path: Path, case2_path: Path) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    proc = run("sitl", "offline", str(case2_path), "--out", str(blocker / "run"))
    assert "cannot write the run directory" in one_error_line(proc, "sitl")


def test_a_port_in_use_leaves_no_run_directory(tmp_path: Path) -> None:
    base = free_port_block(3)
    config = tmp_path / "pair.toml"
    config.write_text(pair_toml(base, base + 2))
    holder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    holder.bind(("127.0.0.1", base + 1))
    try:
        proc = run("sitl", "run", str(config), "--out", str(tmp_path / "run"))
    finally:
        holder.close()
    assert "cannot bind udp" in one_error_line(proc, "sitl")
    assert not (tmp_path / "run").exists()


def test_a_companion_without_a_router_gives_up_in_time(tmp_path: Path) -> None:
    base = free_port_block(3)
    config = tmp_path / "pair.toml"
    text = pair_toml(base, base + 2).replace(
        "[companion]\n", "[companion]\nrouter_timeout_s = 1.0\n"
    )
    config.write_text(text)
    proc = run("usvlink", "control", str(config), "--vessel", "1", timeout_s=60.0)
    line = one_error_line(proc, "usvlink")
    assert f"no Zenoh router at tcp/127.0.0.1:{base + 2} took this session within 1 s" in line


def test_an_unresolvable_autopilot_host(tmp_path: Path) -> None:
    base = free_port_block(3)
    config = tmp_path / "pair.toml"
    config.write_text(pair_toml(base, base + 2))
    proc = run(
        "usvlink", "control", str(config), "--vessel", "1",
        "--connection", "udpout:no-such-host.invalid:14541",
    )  # fmt: skip
    assert "cannot resolve" in one_error_line(proc, "usvlink")
