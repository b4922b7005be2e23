"""``sitl fleet``: the simulator plus one ``usvlink control`` process per vessel.

The simulator (with the Zenoh router, radio and sensors) binds every endpoint, then the
companions start as subprocesses (Zenoh does not survive fork); once every companion's
liveliness token is up, simulated time starts. Companions arm and start the formation at the
scenario's ``[companion] start_s``; the summary covers ``duration_s`` from there, from truth.
A ``Supervisor`` watches the companions meanwhile: an exit is reported (and the companion
restarted when ``[sim] restart_companions`` says so).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from pathlib import Path

from sitl.keys import BusPlan, SigningPlan, plan_signing
from sitl.run import FleetSim
from sitl.scenario import World
from sitl.supervisor import Supervisor
from usvlink.bus.access import vessel_user
from usvlink.errors import UsvlinkError
from usvlink.rundir import sample_log_path

log = logging.getLogger(__name__)
READY_TIMEOUT_S = 90.0
READY_POLL_S = 0.05
#: How long the launcher waits for the stopped companions' last diagnostics.
FINAL_DIAG_TIMEOUT_S = 3.0


class FleetError(UsvlinkError):
    pass


def companion_args(
    vid: int, out: Path, signing: SigningPlan, secure: BusPlan | None, lockstep: bool = False
) -> list[str]:
    """What a companion is told of the run's secrets, whether it runs in lockstep, and where it
    records its control samples."""
    args = ["--lockstep"] if lockstep else []
    args += ["--sample-log", str(sample_log_path(out, vid))]
    if vid in signing.files:
        args += ["--signing-key", str(signing.files[vid])]
    if secure is not None:
        args += ["--zenoh-credentials", str(secure.file(vessel_user(vid)))]
    return args


def run_fleet(
    world: World,
    config: Path,
    out: Path,
    duration_s: float | None,
    speedup: float,
    should_stop: Callable[[], bool],
    on_started: Callable[[FleetSim], None] | None = None,
    progress: Callable[[float, float], None] | None = None,
    sign: bool = False,
    secure: BusPlan | None = None,
    dashboard_stream: bool = False,
    lockstep: bool = False,
) -> dict[str, object] | None:
    scenario = world.fleet
    start_s = scenario.companion.start_s
    duration = scenario.duration_s if duration_s is None else duration_s
    summary = None
    signing = plan_signing(world, out, sign)
    with FleetSim(
        world, out, speedup, True, start_s, signing, secure, dashboard_stream, lockstep
    ) as sim:
        bus = sim.bus
        if bus is None:
            raise FleetError("sitl fleet needs the Zenoh bus: set [sim.router] listen")
        ids = [v.id for v in scenario.vessels]
        supervisor = Supervisor(
            config,
            out,
            ids,
            restart=world.sim.restart_companions,
            extra_args={vid: companion_args(vid, out, signing, secure, lockstep) for vid in ids},
        )
        try:
            with supervisor:
                deadline = time.monotonic() + READY_TIMEOUT_S
                while bus.alive() != set(ids):
                    if should_stop():
                        return None
                    dead = supervisor.dead()
                    if dead:
                        raise FleetError(
                            f"companion of vessel {dead[0]} exited; see its log in {out}"
                        )
                    if time.monotonic() > deadline:
                        missing = sorted(set(ids) - bus.alive())
                        raise FleetError(
                            f"companions {missing} not up after {READY_TIMEOUT_S:.0f} s"
                        )
                    time.sleep(READY_POLL_S)
                if on_started is not None:
                    on_started(sim)

                def stop_or_watch() -> bool:
                    supervisor.poll(sim.t_s, bus.alive())
                    return should_stop()

                sim.run(start_s + duration, stop_or_watch, progress)
                alive_at_end = bus.alive()
            # the supervisor has stopped them: the summary takes their last diagnostics
            silent = bus.await_final_diagnostics(alive_at_end, FINAL_DIAG_TIMEOUT_S)
            if silent:
                log.warning("no last diagnostics from the companions of %s", sorted(silent))
        finally:
            summary = sim.finish(supervisor.report(shift_s=start_s))
    return summary
