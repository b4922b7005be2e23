"""A neighbour's state brought to the receiver's sample time, pure.

A leader's state arrives stamped with the time it was measured; the follower samples its own
telemetry at another instant. Used as is, the leader's position is one sample early at one
instant and one sample late at the next: at 0.2 m/s and 200 Hz that is 1 mm of jitter in the
distance l_ij, which the funnel transformation's gain near its final width (about 2 k / rho)
turns into tens of newtons of surge-force chatter. ``predict_pose`` moves the state over its
age with its own body velocities (u, v, r) held constant: the heading turns at r, the
position moves along the chord at the mid-interval heading, exact for a straight run and
second order in the age for a turn.

``predict_own`` does the same for the follower's own state over the delay from its sample to
the instant its command acts (the companion's share, the link to the autopilot and the wait for
the autopilot to take it), under the command already sent, which acts meanwhile
(``predict_own_over``: several in turn). The funnel laws at
their final widths correct most of an error per sample, so a command computed for a state that
has moved on by the time it acts overshoots; brought to that instant, the command is computed
for the state it will act on (a predictor in the manner of Smith's, docs/controller.md).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from usvlink._jit import jitable
from usvlink.control.angles import wrap
from usvlink.control.formation import VesselPose

#: ``predict_own`` is asked to look at most this many control periods ahead: a delay longer
#: than that is a stall, over which the command in flight says little
OWN_AHEAD_SAMPLES = 4
#: the commands a companion keeps, from when it believes each acts, for ``predict_own_over``
OWN_ACTING_KEPT = OWN_AHEAD_SAMPLES + 2


@jitable
def predict_pose(pose: VesselPose, age_s: float) -> VesselPose:
    """``pose`` as it will be ``age_s`` later (earlier, for a negative age), at constant body
    velocities."""
    if age_s == 0.0:
        return pose
    dpsi = pose.r_radps * age_s
    mid = pose.psi_rad + 0.5 * dpsi
    # the chord of an arc at constant speed: its length shrinks by sinc(dpsi / 2)
    half = 0.5 * dpsi
    chord = math.sin(half) / half if abs(half) > 1e-9 else 1.0
    c, s = math.cos(mid), math.sin(mid)
    dn = (pose.u_mps * c - pose.v_mps * s) * age_s * chord
    de = (pose.u_mps * s + pose.v_mps * c) * age_s * chord
    return VesselPose(
        pose.north_m + dn,
        pose.east_m + de,
        wrap(pose.psi_rad + dpsi),
        pose.u_mps,
        pose.v_mps,
        pose.r_radps,
    )


@jitable
def predict_own(
    pose: VesselPose,
    surge_force_n: float,
    yaw_moment_nm: float,
    surge_inertia_kg: float,
    yaw_inertia_kgm2: float,
    zeta_m: float,
    ahead_s: float,
) -> VesselPose:
    """``pose`` as it will be ``ahead_s`` later under the command still acting (tau_u, tau_r):
    u and r change at tau / m (m11, m33; a zero inertia keeps that velocity), v by -zeta
    times r's change (eq. (2): the yaw moment's sway is -m23 / m22 of its yaw rate), and the
    pose moves with the mean body velocities over the interval. Damping and the Coriolis terms
    are left out: against the hull's eq. (2) over 5-20 ms the prediction lies within 8 % of
    what the command changes, or 2e-4 m/s where it changes little
    (``tests/usvlink/test_prediction.py``)."""
    if ahead_s <= 0.0:
        return pose
    du = surge_force_n * ahead_s / surge_inertia_kg if surge_inertia_kg > 0.0 else 0.0
    dr = yaw_moment_nm * ahead_s / yaw_inertia_kgm2 if yaw_inertia_kgm2 > 0.0 else 0.0
    dv = -zeta_m * dr
    mean = VesselPose(
        pose.north_m,
        pose.east_m,
        pose.psi_rad,
        pose.u_mps + 0.5 * du,
        pose.v_mps + 0.5 * dv,
        pose.r_radps + 0.5 * dr,
    )
    moved = predict_pose(mean, ahead_s)
    return VesselPose(
        moved.north_m,
        moved.east_m,
        moved.psi_rad,
        pose.u_mps + du,
        pose.v_mps + dv,
        pose.r_radps + dr,
    )


@jitable
def predict_own_over(
    pose: VesselPose,
    t_s: float,
    ahead_s: float,
    acting: Sequence[Sequence[float]] | npt.NDArray[np.float64],
    surge_inertia_kg: float,
    yaw_inertia_kgm2: float,
    zeta_m: float,
) -> VesselPose:
    """``pose``, sampled at ``t_s``, brought ``ahead_s`` later under the commands that act
    meanwhile: ``acting`` holds rows (from_s, tau_u, tau_r) in the order they act (a sequence
    of tuples, or an array's rows), each from its ``from_s`` until the next one's; the last one
    from before ``t_s`` acts at ``t_s`` (none: no thrust). Each piece as ``predict_own``."""
    end_s = t_s + ahead_s
    now_s = t_s
    tau_u = 0.0
    tau_r = 0.0
    for n in range(len(acting)):
        from_s = acting[n][0]
        if from_s > now_s:
            if from_s >= end_s:
                break
            pose = predict_own(
                pose, tau_u, tau_r, surge_inertia_kg, yaw_inertia_kgm2, zeta_m, from_s - now_s
            )
            now_s = from_s
        tau_u = acting[n][1]
        tau_r = acting[n][2]
    return predict_own(
        pose, tau_u, tau_r, surge_inertia_kg, yaw_inertia_kgm2, zeta_m, end_s - now_s
    )
