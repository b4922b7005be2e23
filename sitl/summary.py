"""The run summary (``summary.json``), computed from recorded truth over the whole run.

Pure: takes arrays and the scenario, returns a JSON-ready dict. Distances are between the
control points (x-bar, y-bar) of the paper's transformation, as the paper measures them.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from sitl.scenario import World
from usvlink.control.funnel import transformed_error
from usvlink.rundir import json_ready
from usvlink.scenario import FollowerVessel

ERROR_NAMES = ("e1", "e2", "e3", "e4", "e5", "e6")


def control_points(
    world: World, truth: npt.NDArray[np.float64]
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """(m, n) arrays of x-bar and y-bar from (m, n, >=3) truth rows (x, y, psi, ...), with each
    hull's true zeta = m23/m22."""
    zeta = world.zeta_m()
    xb = truth[:, :, 0] + zeta * np.cos(truth[:, :, 2])
    yb = truth[:, :, 1] + zeta * np.sin(truth[:, :, 2])
    return xb, yb


def obstacle_distances(
    world: World, xb: npt.NDArray[np.float64], yb: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]:
    """(m, n, n_obstacles) surface distances from each control point to each obstacle."""
    out = np.empty((*xb.shape, len(world.obstacles)))
    for k, ob in enumerate(world.obstacles):
        out[:, :, k] = np.hypot(xb - ob.north_m, yb - ob.east_m) - ob.radius_m
    return out


def _wrap(a: npt.NDArray[np.float64] | float) -> Any:
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def summarise(
    world: World,
    mode: str,
    t_s: npt.NDArray[np.float64],
    truth: npt.NDArray[np.float64],
    outside_masks: dict[int, npt.NDArray[np.int64]] | None,
    extra: dict[str, Any] | None = None,
    applied: npt.NDArray[np.float64] | None = None,
) -> dict[str, Any]:
    """Build ``summary.json``.

    ``applied`` (m, n, 2), the surge force and yaw moment the hulls got, adds ``law_bound``:
    per follower, the share of samples at the law's own bound (``at_law_bound``) and the
    longest stretch there, which the actuator-limit ``saturated`` never counts.

    ``truth`` is (m, n, 6) in scenario vessel order; ``outside_masks`` maps a follower id to its
    per-sample bit mask of errors outside their funnels (bit n-1 for e_n), as recorded by the
    controller, or is None where the recorder cannot know them (the simulator of a networked
    run): the funnel fields are then null. Constraint checks use truth only.
    """
    scenario = world.fleet
    xb, yb = control_points(world, truth)
    obs = obstacle_distances(world, xb, yb)
    pairs: dict[str, Any] = {}
    obstacles: dict[str, Any] = {}
    held = True
    violations: list[str] = []
    for f in scenario.followers:
        vessel = f
        i = scenario.index_of(vessel.id)
        j = scenario.index_of(f.leader_id)
        dist = np.hypot(xb[:, j] - xb[:, i], yb[:, j] - yb[:, i])
        bearing = np.arctan2(yb[:, j] - yb[:, i], xb[:, j] - xb[:, i])
        key = f"{vessel.id}-{f.leader_id}"
        breaches: dict[str, int] | None = None
        violations_count: int | None = None
        if outside_masks is not None:
            mask = outside_masks.get(vessel.id, np.zeros(len(t_s), dtype=np.int64))
            mask = mask.astype(np.int64)
            breaches = {
                name: int(np.count_nonzero((mask >> n) & 1)) for n, name in enumerate(ERROR_NAMES)
            }
            violations_count = int(np.count_nonzero(mask & 0b11))
        below = dist <= f.min_separation_m
        beyond = dist >= f.comm_range_m
        pair = {
            "min_distance_m": float(dist.min()),
            "max_distance_m": float(dist.max()),
            "t_min_distance_s": float(t_s[int(dist.argmin())]),
            "R_m": f.min_separation_m,
            "L": f.comm_range_m,
            "desired_distance_m": f.desired_distance_m,
            "desired_bearing_rad": f.desired_bearing_rad,
            "final_distance_error_m": float(abs(dist[-1] - f.desired_distance_m)),
            "final_angle_error_rad": float(abs(_wrap(bearing[-1] - f.desired_bearing_rad))),
            "funnel_violations": violations_count,
            "funnel_breaches": breaches,
            "samples_below_R_m": int(np.count_nonzero(below)),
            "samples_beyond_L": int(np.count_nonzero(beyond)),
        }
        pairs[key] = pair
        if below.any() or beyond.any():
            held = False
            violations.append(f"pair {key}: distance left ({f.min_separation_m}, {f.comm_range_m})")
        if obs.shape[2]:
            nearest = obs[:, i, :].min(axis=1)
            k_min = int(nearest.argmin())
            ob_index = int(obs[k_min, i, :].argmin())
            hit = nearest <= f.min_separation_m
            obstacles[str(vessel.id)] = {
                "min_distance_m": float(nearest[k_min]),
                "t_min_distance_s": float(t_s[k_min]),
                "R_m": f.min_separation_m,
                "obstacle_id": world.obstacles[ob_index].id,
                "samples_below_R_m": int(np.count_nonzero(hit)),
            }
            if hit.any():
                held = False
                violations.append(f"vessel {vessel.id}: within R_m of an obstacle")
    summary: dict[str, Any] = {
        "scenario": scenario.name,
        "mode": mode,
        "duration_s": float(t_s[-1] - t_s[0]) if len(t_s) else 0.0,
        "control_rate_hz": world.control_rate_hz,
        "physics_rate_hz": world.sim.physics_rate_hz,
        "samples": len(t_s),
        "pairs": pairs,
        "obstacles": obstacles,
        "constraints_held": held,
        "violations": violations,
    }
    if applied is not None and len(t_s):
        summary["law_bound"] = {
            str(f.id): _bound_stretches(t_s, at_law_bound(world, f.id, applied[:, k, :]))
            for f in scenario.followers
            for k in (scenario.index_of(f.id),)
        }
    if extra:
        summary.update(extra)
    return json_ready(summary)


def _bound_stretches(t_s: npt.NDArray[np.float64], at: npt.NDArray[np.bool_]) -> dict[str, float]:
    """The share of samples at the bound, and the longest run of consecutive ones (s)."""
    longest = run = 0
    for flag in at:
        run = run + 1 if flag else 0
        longest = max(longest, run)
    period = float(t_s[1] - t_s[0]) if len(t_s) > 1 else 0.0
    return {"fraction": float(at.mean()), "longest_s": round(longest * period, 6)}


#: The one place in summary.json for what depends on the wall clock: how long the run took,
#: how far it fell behind, loop latencies. Everything else follows from the scenario and its
#: seed, and in lockstep (``sitl fleet --lockstep``) from nothing else.
WALL_CLOCK = "wall_clock"


def reproducible(summary: dict[str, Any]) -> dict[str, Any]:
    """The summary without its wall-clock part: what two lockstep runs share to the byte."""
    return {k: v for k, v in summary.items() if k != WALL_CLOCK}


def thrust_until_s(
    span: dict[str, Any], t_s: npt.NDArray[np.float64], applied: npt.NDArray[np.float64]
) -> float | None:
    """When a vessel without its companion stopped thrusting, from the simulator's record:
    the start of the stretch of no surge force and no yaw moment that lasts to the end of
    ``span`` (its ``from_s`` when it thrust not at all in it); None when it still thrust then.
    ``applied``: (m, 2), the vessel's surge force and yaw moment at ``t_s``."""
    end = math.inf if span["to_s"] is None else span["to_s"]
    inside = np.flatnonzero((t_s >= span["from_s"]) & (t_s < end))
    if inside.size == 0:
        return None
    thrust = np.any(applied[inside] != 0.0, axis=1)
    if thrust[-1]:
        return None
    driven = np.flatnonzero(thrust)
    return float(t_s[inside[driven[-1] + 1]]) if driven.size else float(span["from_s"])


def mark_uncontrolled(summary: dict[str, Any]) -> None:
    """Say in the summary when a vessel was without its companion: ``all_vessels_controlled``
    false, one violation line per span; and when a follower's companion ran but never used its
    leader's state (``followers_never_led``: it heard none it could take, so it commanded no
    formation at all). ``constraints_held`` stays what truth says, and ``verdict`` carries all
    three."""
    spans = summary.get("uncontrolled") or []
    summary["all_vessels_controlled"] = not spans
    for span in spans:
        to = "the end" if span["to_s"] is None else f"t = {span['to_s']:.2f} s"
        if "thrust_until_s" not in span:
            thrust = ""
        elif span["thrust_until_s"] is None:
            thrust = "; its thrusters still drove at its end"
        else:
            thrust = f"; its thrusters stopped at t = {span['thrust_until_s']:.2f} s"
        summary.setdefault("violations", []).append(
            f"vessel {span['vessel']}: uncontrolled (no companion) from t = {span['from_s']:.2f} s "
            f"to {to}{thrust}"
        )
    # a follower whose companion said its last diagnostics without an age: none used
    ages = summary.get("leader_age_used_ms") or {}
    never = sorted(int(k) for k, a in ages.items() if a is None or not a.get("samples"))
    summary["followers_never_led"] = never
    for vid in never:
        summary.setdefault("violations", []).append(
            f"vessel {vid}: never used its leader's state (none heard that it could take)"
        )
    held = bool(summary.get("constraints_held"))
    if not held:
        summary["verdict"] = "VIOLATED"
    elif spans:
        summary["verdict"] = "held, with a vessel uncontrolled"
    elif never:
        summary["verdict"] = "held, with a follower never led"
    else:
        summary["verdict"] = "held"


def at_law_bound(
    world: World, vessel_id: int, applied: npt.NDArray[np.float64]
) -> npt.NDArray[np.bool_]:
    """Samples whose applied surge force or yaw moment (``applied``, (n, 2)) is within 1 % of
    full scale (the throttle's whole-percent step) of the most the law can ask for,
    k eps(z_limit): 428 N and 428 N m with k = 20. The actuator limit (500 N) is above it, so
    ``saturated`` never counts a follower that bang-bangs on this bound."""
    f = world.fleet.vessel(vessel_id)
    if not isinstance(f, FollowerVessel):
        raise ValueError(f"vessel {vessel_id} leads: it runs no control law")
    eps_max = transformed_error(world.fleet.controller.z_limit)
    bound_u = min(f.max_surge_force_n, f.gains.k_surge * eps_max)
    bound_r = min(f.max_yaw_moment_nm, f.gains.k_yaw_rate * eps_max)
    step_u, step_r = 0.01 * f.max_surge_force_n, 0.01 * f.max_yaw_moment_nm
    return (np.abs(applied[:, 0]) >= bound_u - step_u) | (np.abs(applied[:, 1]) >= bound_r - step_r)
