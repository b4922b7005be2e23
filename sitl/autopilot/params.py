"""The autopilot's parameters: ArduPilot Rover's names, types, defaults and ranges.

Pure: a ``ParameterTable`` holds one vessel's values over the ``ROVER_PARAMETERS`` specs and
says whether a write is taken. Defaults are the firmware's (``Rover/Parameters.cpp``,
``libraries/GCS_MAVLink/GCS.cpp``, ``libraries/RC_Channel``); a scenario's
``[sim.autopilot] params`` (or ``--params FILE``) is the vessel's parameter file over them.

A write is range- and type-checked here, which ArduPilot leaves to the ground station (it only
refuses read-only parameters, "Param write denied"): the simulator refuses a value outside the
parameter's documented range or list, answers with the value it keeps, and says why.
``.parm`` files are MAVProxy's format: ``NAME VALUE`` per line, ``#`` comments.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from usvlink.errors import ScenarioError


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: its default, the values it may take, and whether it is an integer."""

    name: str
    default: float
    low: float
    high: float
    integer: bool = False
    writable: bool = True
    values: tuple[float, ...] = ()  # when given, the only values taken
    doc: str = ""

    def check(self, value: float) -> str | None:
        """Why ``value`` is refused, or None."""
        if not self.writable:
            return "read-only"
        if not math.isfinite(value):
            return "not a finite number"
        if self.integer and value != round(value):
            return "not an integer"
        if self.values and value not in self.values:
            return "not one of " + ", ".join(f"{v:g}" for v in self.values)
        if not self.low <= value <= self.high:
            return f"outside [{self.low:g}, {self.high:g}]"
        return None


def _rc(n: int, role: str) -> tuple[ParamSpec, ...]:
    return (
        ParamSpec(f"RC{n}_MIN", 1100, 800, 2200, True, doc=f"{role} channel: lowest PWM (us)"),
        ParamSpec(f"RC{n}_TRIM", 1500, 800, 2200, True, doc=f"{role} channel: neutral PWM (us)"),
        ParamSpec(f"RC{n}_MAX", 1900, 800, 2200, True, doc=f"{role} channel: highest PWM (us)"),
        ParamSpec(f"RC{n}_DZ", 30, 0, 200, True, doc=f"{role} channel: dead zone around trim (us)"),
    )


#: ArduPilot's SRn_ stream-rate groups that mean something here -> MAV_DATA_STREAM ids.
STREAM_GROUPS = {
    "EXT_STAT": 2,  # MAV_DATA_STREAM_EXTENDED_STATUS
    "RC_CHAN": 3,  # MAV_DATA_STREAM_RC_CHANNELS
    "POSITION": 6,
    "EXTRA1": 10,
    "EXTRA2": 11,
    "EXTRA3": 12,
}
#: SRn: the serial port n of the link, as a Rover boat is wired: TELEM1 (SERIAL1) the telemetry
#: radio to the ground station (here the fleet GCS stream), TELEM2 (SERIAL2) the companion (here
#: the vessel's own link).
STREAM_PORTS = {1: "gcs", 2: "own"}


def stream_parameter(port: int, group: str) -> str:
    return f"SR{port}_{group}"


def _streams() -> tuple[ParamSpec, ...]:
    return tuple(
        ParamSpec(
            stream_parameter(port, group),
            0.0,
            0,
            50,
            doc=f"{'GCS stream' if link == 'gcs' else 'own link'}: {group} rate (Hz)",
        )
        for port, link in STREAM_PORTS.items()
        for group in STREAM_GROUPS
    )


#: The parameters the simulated Rover keeps, in the order PARAM_REQUEST_LIST sends them.
ROVER_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("SYSID_THISMAV", 1, 1, 255, True, writable=False, doc="this vehicle's system id"),
    ParamSpec("FRAME_CLASS", 2, 0, 3, True, writable=False, doc="2: boat"),
    ParamSpec("MAV_GCS_SYSID", 255, 1, 255, True, doc="the ground station's system id"),
    ParamSpec(
        "MAV_GCS_SYSID_HI", 0, 0, 255, True, doc="at or above MAV_GCS_SYSID: GCS ids up to this"
    ),
    ParamSpec(
        "MAV_OPTIONS", 0, 0, 1, True, doc="bit 0: take MAVLink only from GCS ids and our own"
    ),
    ParamSpec(
        "FS_ACTION", 2, 0, 6, True, doc="0 nothing, 1 RTL, 2 Hold, 3-4 SmartRTL, 5 disarm, 6 Loiter"
    ),
    ParamSpec("MOT_THR_MAX", 100, 5, 100, True, doc="the most throttle applied (%)"),
    ParamSpec(
        "MOT_SLEWRATE",
        100,
        0,
        1000,
        True,
        doc="the throttle moves at most this fast (%/s); 0: at once (AP_MotorsUGV)",
    ),
    ParamSpec(
        "MOT_THR_MIN",
        0,
        0,
        20,
        True,
        doc="each throttle output starts at this either side of zero (%; AP_MotorsUGV)",
    ),
    ParamSpec(
        "MOT_THST_EXPO",
        0.0,
        -1.0,
        1.0,
        doc="the thruster's thrust curve the throttle outputs undo; 0: linear (AP_MotorsUGV)",
    ),
    ParamSpec(
        "MOT_THST_ASYM",
        1.0,
        1.0,
        10.0,
        doc="skid-steering: forward thrust over astern; astern outputs are scaled up by it",
    ),
    ParamSpec(
        "MOT_STR_THR_MIX",
        0.5,
        0.2,
        1.0,
        doc="skid-steering, past full scale: 0.5 scales both back, above steering first",
    ),
    ParamSpec(
        "MOT_REV_DELAY",
        0.0,
        0.0,
        1.0,
        doc="a throttle output changing sign is held at zero this long (s); 0: at once",
    ),
    ParamSpec(
        "MANUAL_STR_EXPO",
        0.0,
        -0.5,
        0.95,
        doc="MANUAL's steering curve (1 - e) x / (1 - e |x|); 0: as read (ModeManual)",
    ),
    ParamSpec(
        "SERVO1_FUNCTION",
        26,
        0,
        200,
        True,
        doc="output 1: 26 steering servo, 73 left throttle (with 74: a skid-steering boat)",
    ),
    ParamSpec(
        "SERVO3_FUNCTION",
        70,
        0,
        200,
        True,
        doc="output 3: 70 throttle, 74 right throttle (with 73: a skid-steering boat)",
    ),
    ParamSpec(
        "PILOT_STEER_TYPE",
        0,
        0,
        3,
        True,
        doc="0, 2: steering reversed when reversing; 1: two paddles; 3: steering unchanged",
    ),
    ParamSpec(
        "SCHED_LOOP_RATE",
        50,
        50,
        400,
        True,
        doc="main loop (Hz, read at boot): no message is sent faster than 0.8 x it",
    ),
    ParamSpec("FS_TIMEOUT", 1.5, 1, 100, doc="a failsafe condition lasts this long before action"),
    ParamSpec(
        "FS_THR_ENABLE", 1, 0, 2, True, doc="radio failsafe: 0 off, 1 on, 2 on, AUTO goes on"
    ),
    ParamSpec("FS_GCS_ENABLE", 0, 0, 2, True, doc="GCS failsafe: 0 off, 1 on, 2 on, AUTO goes on"),
    ParamSpec("FS_GCS_TIMEOUT", 5, 2, 120, doc="GCS silent this long: GCS failsafe"),
    ParamSpec("FS_OPTIONS", 0, 0, 1, True, doc="bit 0: failsafes act in Hold too"),
    ParamSpec(
        "RC_OVERRIDE_TIME", 3.0, -1, 120, doc="an override lasts this long; 0 none, -1 forever"
    ),
    ParamSpec("RC_FS_TIMEOUT", 1.0, 0.5, 10, doc="no new RC input this long: radio failsafe"),
    ParamSpec(
        "FS_THR_VALUE", 910, 910, 1100, True, doc="throttle channel below this (us): radio failsafe"
    ),
    ParamSpec("WP_SPEED", 2.0, 0, 100, doc="AUTO: speed along the route (m/s)"),
    ParamSpec("WP_RADIUS", 2.0, 0, 1000, doc="AUTO: a waypoint is reached this close (m)"),
    ParamSpec("ATC_STR_RAT_MAX", 120.0, 0, 1000, doc="the fastest turn (deg/s)"),
    ParamSpec("RTL_SPEED", 0.0, 0, 100, doc="RTL: speed home (m/s); 0 takes WP_SPEED"),
    ParamSpec("LOIT_RADIUS", 2.0, 0, 20, doc="LOITER: the boat drifts this close (m)"),
    ParamSpec("LOIT_SPEED_GAIN", 0.5, 0, 5, doc="LOITER: speed per metre outside the radius (1/s)"),
    *_rc(1, "steering"),
    *_rc(3, "throttle"),
    *_streams(),
    ParamSpec("USV_MAX_SURGE_N", 500.0, 1e-3, 1e5, writable=False, doc="sim: full-throttle force"),
    ParamSpec("USV_MAX_YAW_NM", 500.0, 1e-3, 1e5, writable=False, doc="sim: full-steering moment"),
)

SPECS: dict[str, ParamSpec] = {p.name: p for p in ROVER_PARAMETERS}


def check_assignments(values: Mapping[str, float], prefix: str = "") -> dict[str, float]:
    """Validate a parameter file's assignments: every name known, every value taken.

    Read-only parameters may not be assigned (the simulator sets them from the scenario).
    Raises ``ScenarioError`` naming the parameter (after ``prefix``) and the reason.
    """
    out: dict[str, float] = {}
    for name, raw in values.items():
        spec = SPECS.get(name)
        if spec is None:
            raise ScenarioError(f"{prefix}{name}", "unknown parameter")
        if isinstance(raw, bool) or not isinstance(raw, int | float):
            raise ScenarioError(f"{prefix}{name}", f"expected a number, got {raw!r}")
        why = spec.check(float(raw))
        if why is not None:
            raise ScenarioError(f"{prefix}{name}", f"{why} (got {raw!r})")
        out[name] = float(raw)
    return out


class ParameterTable:
    """One vessel's parameter values; ``set`` is how a ground station changes them."""

    def __init__(self, fixed: Mapping[str, float], assigned: Mapping[str, float]) -> None:
        """``fixed``: read-only values the simulator owns (sysid, actuator limits);
        ``assigned``: the parameter file (validated by ``check_assignments``)."""
        self._values = {p.name: float(p.default) for p in ROVER_PARAMETERS}
        for name, value in fixed.items():
            if name not in self._values:
                raise ScenarioError(name, "unknown parameter")
            self._values[name] = float(value)
        self._values.update(check_assignments(assigned))
        self._names = [p.name for p in ROVER_PARAMETERS]
        #: counts the values taken by ``set``: what is derived from them can be kept until then
        self.version = 0

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def __len__(self) -> int:
        return len(self._names)

    def name_at(self, index: int) -> str | None:
        return self._names[index] if 0 <= index < len(self._names) else None

    def index_of(self, name: str) -> int | None:
        return self._names.index(name) if name in self._values else None

    def items(self) -> list[tuple[str, float]]:
        return [(n, self._values[n]) for n in self._names]

    def set(self, name: str, value: float) -> str | None:
        """Take ``value`` for ``name``; or why not (the value is then unchanged)."""
        spec = SPECS.get(name)
        if spec is None:
            return "unknown parameter"
        why = spec.check(value)
        if why is None:
            self._values[name] = float(round(value)) if spec.integer else float(value)
            self.version += 1
        return why

    def is_integer(self, name: str) -> bool:
        return SPECS[name].integer


def format_parm(items: Iterable[tuple[str, float]]) -> str:
    """Parameters as a MAVProxy ``.parm`` file."""
    lines = []
    for name, value in items:
        text = f"{int(value)}" if value == int(value) else f"{value:.9g}"
        lines.append(f"{name:<16} {text}")
    return "\n".join(lines) + "\n"


def parse_parm(text: str, where: str = "params") -> dict[str, float]:
    """A MAVProxy ``.parm`` file (``NAME VALUE`` or ``NAME,VALUE`` per line; ``#`` comments).
    Raises ``ScenarioError`` naming the line."""
    out: dict[str, float] = {}
    for number, line in enumerate(text.splitlines(), 1):
        body = line.split("#", 1)[0].strip()
        if not body:
            continue
        fields = body.replace(",", " ").split()
        if len(fields) != 2:
            raise ScenarioError(f"{where}:{number}", f"expected NAME VALUE, got {line.strip()!r}")
        try:
            out[fields[0]] = float(fields[1])
        except ValueError:
            why = f"{fields[0]}: not a number: {fields[1]!r}"
            raise ScenarioError(f"{where}:{number}", why) from None
    return out


def load_parm(path: Path) -> dict[str, float]:
    """Read and check a ``.parm`` file."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(str(path), str(exc.strerror or exc)) from None
    return check_assignments(parse_parm(text, str(path)), f"{path}: ")
