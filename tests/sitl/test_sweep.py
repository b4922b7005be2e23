"""Campaigns: validated before anything runs, the same rows on a local pool and on a Dask
cluster (real scheduler and worker processes), failures recorded, resumed without redoing."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from concurrent.futures import Executor
from pathlib import Path
from typing import Any

import pytest

from sitl.campaign import load_campaign
from sitl.sweep import local_executor, read_rows, run_campaign
from usvlink.errors import RunDirectoryError, ScenarioError

ROOT = Path(__file__).resolve().parents[2]

SMALL = """
[campaign]
name = "small"
scenario = "{scenario}"
seeds = 2

[campaign.set]
"scenario.duration_s" = 4.0

[[axis]]
key = "sim.radio.loss_probability"
values = [0.0, 0.5]

[[axis]]
keys = ["controller.control_rate_hz", "sim.log_rate_hz"]
values = [200.0, 300.0]      # 300 Hz does not divide the 1 kHz physics: those runs fail
"""


def small_campaign(tmp_path: Path, body: str = SMALL) -> Path:
    path = tmp_path / "small.toml"
    path.write_text(body.format(scenario=ROOT / "configs" / "paper_case2.toml"))
    return path


def comparable(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    """Rows without their wall time, in run order."""
    return sorted(({k: v for k, v in r.items() if k != "wall_time_s"} for r in rows),
                  key=lambda r: r["run_id"])  # fmt: skip


def test_a_campaign_expands_its_axes_and_seeds(tmp_path: Path) -> None:
    c = load_campaign(small_campaign(tmp_path))
    assert len(c.points) == 2 * 2 * 2
    assert c.axis_names == ["sim.radio.loss_probability", "controller.control_rate_hz"]
    p = c.points[0]
    assert p.changes["scenario.duration_s"] == 4.0 and p.changes["sim.radio.seed"] == 1
    assert p.changes["sim.log_rate_hz"] == p.changes["controller.control_rate_hz"]
    assert len({q.run_id for q in c.points}) == len(c.points)
    # the same file, the same ids (a resumed campaign finds its runs)
    assert [q.run_id for q in load_campaign(small_campaign(tmp_path)).points] == [
        q.run_id for q in c.points
    ]


@pytest.mark.parametrize(
    ("change", "key"),
    [
        (("sim.radio.loss_probability", "sim.radio.loss_probabilty"), "axis[0]: sim.radio"),
        (("seeds = 2", "seeds = 0"), "campaign.seeds"),
        (('"scenario.duration_s" = 4.0', '"scenario.duration" = 4.0'), "campaign.set"),
        (
            ("values = [0.0, 0.5]", "values = [0.0, 0.5]\nrange = {{start=0, stop=1, num=2}}"),
            "axis",
        ),
    ],
)
def test_a_malformed_campaign_names_the_key(
    tmp_path: Path, change: tuple[str, str], key: str
) -> None:
    with pytest.raises(ScenarioError) as err:
        load_campaign(small_campaign(tmp_path, SMALL.replace(*change, 1)))
    assert str(err.value).startswith(key), str(err.value)


def test_a_campaign_keeps_the_figures_it_names(tmp_path: Path) -> None:
    body = SMALL.replace("seeds = 2", 'seeds = 2\nkeep = ["margin_3-2_to_R_m", "violations"]')
    c = load_campaign(small_campaign(tmp_path, body))
    assert c.columns[-4:] == ["worst_margin_m", "margin_3-2_to_R_m", "violations", "error"]
    full = load_campaign(small_campaign(tmp_path)).columns
    assert "obstacle_margin_m" in full and "margin_1-0_to_L" in full


def test_random_draws_stay_inside_the_start_conditions(tmp_path: Path) -> None:
    """Draws outside condition (22) are drawn again: every point starts inside it."""
    from usvlink.control.conditions import funnel_condition_violations

    body = """
[campaign]
name = "poses"
scenario = "{scenario}"
[random]
count = 30
seed = 5
[[random.axis]]
key = "vessel[1].sim.initial.y_m"
uniform = {{ low = -12.0, high = 2.0 }}
"""
    c = load_campaign(small_campaign(tmp_path, body))
    assert len(c.points) == 30
    ys = [p.values["vessel[1].sim.initial.y_m"] for p in c.points]
    assert len(set(ys)) == 30
    for p in c.points:
        w = c.world(p)
        assert not funnel_condition_violations(w.fleet, w.initial_poses(), w.obstacle_table())


def _run(campaign: Path, out: Path, executor: Executor, **kw: Any) -> dict[str, int]:
    return run_campaign(load_campaign(campaign), out, executor, **kw)


def test_local_pool_and_dask_cluster_give_the_same_rows(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    campaign = small_campaign(tmp_path)
    base = str(load_campaign(campaign).base_path)
    with local_executor(2, base) as pool:
        counts = _run(campaign, tmp_path / "local", pool)
    assert counts == {"total": 8, "skipped": 0, "done": 8, "failed": 4, "remaining": 0}
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
            host="127.0.0.1", scheduler_port=0,
        ) as cluster,
        distributed.Client(cluster) as client,
    ):  # fmt: skip
        from sitl.sweep import warm

        client.run(warm, base)
        _run(campaign, tmp_path / "dask", client.get_executor())
    local, dask = read_rows(tmp_path / "local"), read_rows(tmp_path / "dask")
    assert comparable(local) == comparable(dask)
    failed = [r for r in local if r["status"] == "failed"]
    assert len(failed) == 4 and all("sim.physics_rate_hz" in r["error"] for r in failed)
    held = [r for r in local if r["status"] == "ok"]
    assert all(r["constraints_held"] == "True" for r in held)
    assert all(float(r["worst_margin_m"]) > 0 for r in held)


def test_a_stopped_campaign_resumes_without_redoing_its_runs(tmp_path: Path) -> None:
    campaign = small_campaign(tmp_path)
    out = tmp_path / "sweep"
    base = str(load_campaign(campaign).base_path)
    calls: list[int] = []

    def stop_after_first() -> bool:
        calls.append(1)
        return len(read_rows(out)) >= 1 if (out / "runs.csv").exists() else False

    with local_executor(1, base) as pool:
        first = _run(campaign, out, pool, should_stop=stop_after_first, max_in_flight=1)
    assert 1 <= first["done"] < 8 and first["remaining"] == 8 - first["done"]
    done_before = {r["run_id"] for r in read_rows(out)}
    with local_executor(2, base) as pool:
        second = _run(campaign, out, pool)
    assert second["skipped"] == len(done_before)
    assert second["done"] == 8 - len(done_before)
    rows = read_rows(out)
    assert len(rows) == 8 and len({r["run_id"] for r in rows}) == 8
    # the directory now belongs to this campaign: another one is refused, not mixed in
    other = small_campaign(tmp_path, SMALL.replace("seeds = 2", "seeds = 3"))
    with local_executor(1, base) as pool, pytest.raises(RunDirectoryError, match="another"):
        _run(other, out, pool)


def test_sweep_command_and_its_map(tmp_path: Path) -> None:
    """``sitl sweep`` runs the campaign, ``usvlink report`` draws its map, and the worst run's
    command gives the figures of its row."""
    campaign = small_campaign(
        tmp_path, SMALL.replace("values = [200.0, 300.0]", "values = [200.0, 100.0]")
    )
    out = tmp_path / "sweep"
    proc = subprocess.run(
        [sys.executable, "-m", "sitl", "sweep", str(campaign), "--out", str(out), "--workers", "2"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "8 run now (0 failed), 0 left" in proc.stdout
    rep = subprocess.run(
        [sys.executable, "-m", "usvlink", "report", str(out)],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert rep.returncode == 0, rep.stderr
    name = "margin-sim_radio_loss_probability-controller_control_rate_hz"
    for ext in ("png", "svg"):
        assert (out / f"{name}.{ext}").stat().st_size > 1000
    text = (out / "report.md").read_text()
    assert "8 run: 8 held" in text
    command = next(line for line in text.splitlines() if ": sitl offline " in line)
    run_id, _, cmd = command.partition(": ")
    args = cmd.split()[2:]  # after "sitl offline"
    repro = tmp_path / "repro"
    args[args.index("--out") + 1] = str(repro)
    again = subprocess.run(
        [sys.executable, "-m", "sitl", "offline", *args, "-q"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert again.returncode == 0, again.stderr
    summary = json.loads((repro / "summary.json").read_text())
    with (out / "runs.csv").open(newline="") as fh:
        row = next(r for r in csv.DictReader(fh) if r["run_id"] == run_id)
    from sitl.sweep import figures

    assert f"{figures(summary)['worst_margin_m']:.6g}" == row["worst_margin_m"]
    assert str(figures(summary)["breaches"]) == row["breaches"]


def test_ctrl_c_stops_the_sweep_command_and_the_same_command_resumes(tmp_path: Path) -> None:
    """SIGINT to ``sitl sweep`` (what Ctrl-C sends): the running points finish and are kept, it
    exits 130 saying so; the same command then runs only what is left."""
    import signal
    import time

    body = (
        SMALL.replace("values = [200.0, 300.0]", "values = [200.0, 100.0]")
        .replace("seeds = 2", "seeds = 4")
        .replace('"scenario.duration_s" = 4.0', '"scenario.duration_s" = 20.0')  # 16 x 0.5 s
    )
    campaign = small_campaign(tmp_path, body)
    out = tmp_path / "sweep"
    cmd = [
        sys.executable,
        "-m",
        "sitl",
        "sweep",
        str(campaign),
        "--out",
        str(out),
        "--workers",
        "1",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and proc.poll() is None:
            if (out / "runs.csv").exists() and len(read_rows(out)) >= 1:
                break
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stderr
    assert "stopped early: the same command resumes it" in stdout
    done = len(read_rows(out))
    assert 1 <= done < 16
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    assert f"{done} already done, {16 - done} run now (0 failed), 0 left" in again.stdout
    rows = read_rows(out)
    assert len(rows) == 16 and len({r["run_id"] for r in rows}) == 16
