"""Run a campaign's points offline on an executor: a local process pool or a Dask cluster.

One code path for both: the runs are submitted to a ``concurrent.futures.Executor`` handed in
(``ProcessPoolExecutor`` locally; ``distributed.Client.get_executor()`` on a cluster). Each
worker compiles the kernel once (``warm``, run as the pool's initializer or on every Dask
worker). Each finished run is one row appended to ``runs.csv`` at once, so a campaign stopped by
Ctrl-C (or killed) resumes where it stopped: points whose row is there are skipped. A run that
raises is a row with ``status = failed`` and its error; the campaign goes on.
"""

from __future__ import annotations

import csv
import functools
import json
import logging
import math
import time
import traceback
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Executor, Future, wait
from pathlib import Path
from typing import Any

import numpy as np

from sitl.campaign import Campaign, Point
from sitl.scenario import World
from usvlink.errors import RunDirectoryError
from usvlink.rundir import json_ready

log = logging.getLogger(__name__)

RUNS_CSV = "runs.csv"
CAMPAIGN_JSON = "campaign.json"
#: saturation is counted after the funnels' transient, as the acceptance of issue #10 does
SATURATION_FROM_S = 30.0

Progress = Callable[[int, int, int], None]  # (done, failed, total)


def init_worker(base_path: str) -> None:
    """A local worker: Ctrl-C is the parent's to handle (it stops submitting and lets the
    running points finish); then warm the kernel."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    warm(base_path)


def warm(base_path: str) -> None:
    """Compile (or load from numba's cache) the offline kernel in this process, once: a
    50 ms run of the campaign's base scenario."""
    from sitl.offline import run_closed_loop
    from sitl.scenario import load_world

    world = load_world(base_path)
    run_closed_loop(world.variant({"scenario.duration_s": 2.0 / world.control_rate_hz}))


@functools.lru_cache(maxsize=4)
def _base_world(base_path: str, mtime_ns: int) -> World:
    """The base scenario, read once per worker (and again if the file changes)."""
    from sitl.scenario import load_world

    return load_world(base_path)


def run_point(base_path: str, changes: dict[str, Any]) -> dict[str, Any]:
    """One offline run of the base scenario with ``changes``; its row's figures. Never raises:
    an error is a failed row (the columns it cannot fill are left empty)."""
    start = time.perf_counter()
    try:
        from sitl.offline import outside_masks, run_closed_loop
        from sitl.summary import summarise

        base = _base_world(base_path, Path(base_path).stat().st_mtime_ns)
        world = base.variant(changes)
        record = run_closed_loop(world)
        summary = summarise(
            world, "offline", record.t_s, record.truth, outside_masks(world, record)
        )
        late = record.t_s >= min(SATURATION_FROM_S, world.duration_s / 2)
        saturated = max(
            (float(record.saturated[late, i].mean()) for i in record.follower_rows), default=0.0
        )
        return {
            "status": "ok",
            **figures(summary),
            "saturated_fraction": saturated,
            "violations": "; ".join(summary["violations"]),
            "wall_time_s": time.perf_counter() - start,
            "error": "",
            "pairs": summary["pairs"],
            "obstacles": summary["obstacles"],
        }
    except Exception as exc:  # a run that raises is recorded, the campaign goes on
        log.debug("run failed: %s", traceback.format_exc())
        return {
            "status": "failed",
            "wall_time_s": time.perf_counter() - start,
            "error": f"{type(exc).__name__}: {exc}",
        }


def figures(summary: dict[str, Any]) -> dict[str, Any]:
    """The figures of merit of one summary, with the worst margin of each pair to R_m and L."""
    out: dict[str, Any] = {"constraints_held": bool(summary["constraints_held"])}
    worst = math.inf
    breaches = 0
    final = 0.0
    for key, p in summary["pairs"].items():
        to_rm = p["min_distance_m"] - p["R_m"]
        to_l = p["L"] - p["max_distance_m"]
        out[f"margin_{key}_to_R_m"] = to_rm
        out[f"margin_{key}_to_L"] = to_l
        worst = min(worst, to_rm, to_l)
        breaches += int(p.get("funnel_violations") or 0)
        final = max(final, p["final_distance_error_m"])
    obstacle = min(
        (o["min_distance_m"] - o["R_m"] for o in summary["obstacles"].values()), default=math.inf
    )
    out["obstacle_margin_m"] = obstacle
    out["worst_margin_m"] = min(worst, obstacle)
    out["final_error_m"] = final
    out["breaches"] = breaches
    return out


def _existing(path: Path) -> tuple[list[str] | None, set[str]]:
    """The header of ``runs.csv`` (None when there is none yet) and the run ids in it (a
    resumed campaign skips them)."""
    if not path.exists():
        return None, set()
    with path.open(newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        ids = {row["run_id"] for row in reader if row.get("run_id")}
        return list(reader.fieldnames or []), ids


def read_rows(out_dir: Path) -> list[dict[str, str]]:
    with (out_dir / RUNS_CSV).open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def run_campaign(
    campaign: Campaign,
    out_dir: Path,
    executor: Executor,
    should_stop: Callable[[], bool] = lambda: False,
    progress: Progress | None = None,
    max_in_flight: int = 64,
) -> dict[str, int]:
    """Run every point not yet in ``out_dir/runs.csv`` on ``executor``; append a row as each
    finishes. Stops submitting when ``should_stop()`` and waits for what is running. Counts."""
    out_dir.mkdir(parents=True, exist_ok=True)
    _write_campaign(campaign, out_dir)
    path = out_dir / RUNS_CSV
    columns = campaign.columns
    existing, done_ids = _existing(path)
    if existing is not None and existing != columns:
        raise RunDirectoryError(f"{path} has other columns (another version wrote it)")
    new_file = existing is None
    todo = [p for p in campaign.points if p.run_id not in done_ids]
    skipped = len(campaign.points) - len(todo)
    counts = {"total": len(campaign.points), "skipped": skipped, "done": 0, "failed": 0}
    base = str(campaign.base_path)
    with path.open("a", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, columns, extrasaction="ignore")
        if new_file:
            writer.writeheader()
        pending: dict[Future[dict[str, Any]], Point] = {}
        queue = iter(todo)

        def submit_more() -> None:
            while len(pending) < max_in_flight and not should_stop():
                point = next(queue, None)
                if point is None:
                    return
                pending[executor.submit(run_point, base, point.changes)] = point

        submit_more()
        while pending:
            finished, _ = wait(list(pending), timeout=0.5, return_when=FIRST_COMPLETED)
            for fut in finished:
                point = pending.pop(fut)
                try:
                    result = fut.result()
                except Exception as exc:  # the executor itself failed the task
                    result = {"status": "failed", "error": f"{type(exc).__name__}: {exc}"}
                writer.writerow(row(point, result))
                fh.flush()
                counts["done"] += 1
                counts["failed"] += result.get("status") != "ok"
                if result.get("status") == "ok" and not result["constraints_held"]:
                    _write_broken(out_dir, point, result)
            if progress is not None:
                progress(skipped + counts["done"], counts["failed"], len(campaign.points))
            if should_stop():
                for fut in list(pending):
                    if fut.cancel():
                        pending.pop(fut)
            else:
                submit_more()
    counts["remaining"] = counts["total"] - counts["skipped"] - counts["done"]
    return counts


def row(point: Point, result: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {**point.values, "run_id": point.run_id, "seed": point.seed}
    for key, value in result.items():
        if isinstance(value, float | np.floating):
            out[key] = f"{float(value):.6g}"
        else:
            out[key] = value
    return out


def _write_campaign(campaign: Campaign, out_dir: Path) -> None:
    path = out_dir / CAMPAIGN_JSON
    text = json.dumps(campaign.as_run(), indent=1, default=float) + "\n"
    points = json.loads(text)["points"]  # as written: tuples become lists
    if path.exists() and json.loads(path.read_text())["points"] != points:
        raise RunDirectoryError(
            f"{out_dir} holds another campaign (its points differ); choose another --out"
        )
    path.write_text(text, encoding="utf-8")


def _write_broken(out_dir: Path, point: Point, result: dict[str, Any]) -> None:
    """A broken run's pairs and obstacles, for the report's table of the worst runs."""
    d = out_dir / "broken"
    d.mkdir(exist_ok=True)
    record = {
        "run_id": point.run_id,
        "changes": point.changes,
        **{k: result.get(k) for k in ("pairs", "obstacles")},
    }
    (d / f"{point.run_id}.json").write_text(
        json.dumps(json_ready(record), indent=1) + "\n", encoding="utf-8"
    )


def local_executor(workers: int, base_path: str) -> Executor:
    """A process pool whose workers compile the kernel once when they start."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    # spawn, not fork: the parent holds threads (rich's progress refresh)
    return ProcessPoolExecutor(
        workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=init_worker,
        initargs=(base_path,),
    )
