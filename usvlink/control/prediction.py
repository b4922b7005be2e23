"""A neighbour's state brought to the receiver's sample time, pure.

A leader's state arrives stamped with the time it was measured; the follower samples its own
telemetry at another instant. Used as is, the leader's position is one sample early at one
instant and one sample late at the next: at 0.2 m/s and 200 Hz that is 1 mm of jitter in the
distance l_ij, which the funnel transformation's gain near its final width (about 2 k / rho)
turns into tens of newtons of surge-force chatter. ``predict_pose`` moves the state over its
age with its own body velocities (u, v, r) held constant: the heading turns at r, the
position moves along the chord at the mid-interval heading, exact for a straight run and
second order in the age for a turn.
"""

from __future__ import annotations

import math

from usvlink._jit import jitable
from usvlink.control.angles import wrap
from usvlink.control.formation import VesselPose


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
