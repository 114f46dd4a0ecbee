"""The lab's configuration files, read and validated: ``hardware/*.toml``, ``calibration/*.toml``.

Files use the units people measure in (metres, degrees, seconds; field names say which:
``heading_deg``); everything handed on is SI (radians). Any wrong or missing field is a
``ConfigError`` whose message is one line naming the file, the field and what was
expected, e.g. ``calibration/lab.toml: lidars[1].bearing_bound_deg: expected a positive
angle in degrees, got -3``. A key the schema does not know is an error too, with the
nearest known key as a suggestion (a misspelt ``serail`` would otherwise silently turn the
wrong-port check off).

Default paths (``hardware/lab.toml``, ``calibration/lab.toml``, ``recordings``) are
relative to the working directory when they exist there, else to the project's folder
(``default_path``), so ``hilloc config check`` works from anywhere in a checkout.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any


class ConfigError(ValueError):
    """A configuration file that cannot be used; the message names file and field."""


@dataclass(frozen=True)
class LidarHardware:
    lidar_id: str
    port: str
    serial: str | None
    scan_mode: str


@dataclass(frozen=True)
class NatNetHardware:
    server: str
    command_port: int
    local_address: str | None  # None: the interface that routes to the server
    multicast_group: str | None
    up_axis: str
    robot_body: str
    data_port: int = 1511  # where multicast frames arrive (Motive's default)


@dataclass(frozen=True)
class TransportConfig:
    """``[transport]``: how ``--transport zenoh`` reaches nodes on other hosts (hilloc/transport/)."""

    lab_id: str  # the <lab> of the key expressions hilloc/<lab>/...
    listen: tuple[str, ...]  # Zenoh endpoints this host listens on, e.g. "tcp/0.0.0.0:7447"
    connect: tuple[str, ...]  # Zenoh endpoints this host connects to, e.g. "tcp/10.0.0.2:7447"
    multicast_scouting: bool = False
    clock_drift_ppm: float = 100.0  # bound on how much faster one host's clock runs than another's
    clock_sync_interval_s: float = 0.5
    max_clock_bound_s: float = 0.005  # samples whose time is less certain than this are refused
    node_timeout_s: float = 1.0  # a node silent for this long is reported gone


@dataclass(frozen=True)
class RobotHardware:
    """``[[robots]]``: one of several robots tracked at once, each carrying a marker bar."""

    name: str  # its rigid body in Motive (the ground truth)
    radius_m: float
    max_speed_mps: float | None  # None: the calibration's v_max
    start: tuple[float, float, float, float] | None  # (xmin, ymin, xmax, ymax) it (re)starts in; None: the field


ROBOT_KEYS = ("name", "radius_m", "max_speed_mps", "start")


def _robots(root: _Fields, default_radius_m: float) -> tuple[RobotHardware, ...]:
    if "robots" not in root.table:
        return ()
    robots = []
    for f in root.tables("robots"):
        for key in f.table:
            if key not in ROBOT_KEYS:
                raise ConfigError(f"{f.source}: {f.prefix}{key}: unknown key; expected one of {', '.join(ROBOT_KEYS)}")
        name = f.text("name", expected="the robot's rigid body name in Motive")
        if name in [r.name for r in robots]:
            raise f.fail("name", "a rigid body not used by another robot", name)
        start = f.get("start", None)
        if start is not None and not (
            isinstance(start, list) and len(start) == 4
            and all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in start)
            and start[0] < start[2] and start[1] < start[3]
        ):  # fmt: skip
            raise f.fail("start", "a box [xmin_m, ymin_m, xmax_m, ymax_m] with xmin < xmax, ymin < ymax", start)
        speed = f.get("max_speed_mps", None)
        robots.append(RobotHardware(
            name=name,
            radius_m=f.number("radius_m", "a radius in metres >= 0", low=0, default=default_radius_m),
            max_speed_mps=None if speed is None else f.number("max_speed_mps", "a speed in m/s > 0", low=0,
                                                              low_open=True),
            start=None if start is None else tuple(float(v) for v in start),
        ))  # fmt: skip
    return tuple(robots)


TRANSPORT_KEYS = ("lab_id", "listen", "connect", "multicast_scouting", "clock_drift_ppm", "clock_sync_interval_s",
                  "max_clock_bound_s", "node_timeout_s")  # fmt: skip
_ENDPOINT = r"(tcp|udp|tls|quic|ws|unixsock-stream)/\S+"


def _transport(root: _Fields) -> TransportConfig | None:
    if "transport" not in root.table:
        return None
    t = root.table_of("transport")
    for key in t.table:
        if key not in TRANSPORT_KEYS:
            raise ConfigError(f"{t.source}: {t.prefix}{key}: unknown key; expected one of {', '.join(TRANSPORT_KEYS)}")

    def endpoints(key: str) -> tuple[str, ...]:
        value = t.get(key, [], "a list of Zenoh endpoints")
        if not isinstance(value, list) or not all(isinstance(v, str) and re.fullmatch(_ENDPOINT, v) for v in value):
            raise t.fail(key, 'a list of Zenoh endpoints such as ["tcp/10.0.0.2:7447"]', value)
        return tuple(value)

    scouting = t.get("multicast_scouting", False, "true or false")
    if not isinstance(scouting, bool):
        raise t.fail("multicast_scouting", "true or false", scouting)
    return TransportConfig(
        lab_id=t.text("lab_id", pattern=r"[A-Za-z0-9_\-]+", expected="an id of letters, digits, '_' or '-'"),
        listen=endpoints("listen"),
        connect=endpoints("connect"),
        multicast_scouting=scouting,
        clock_drift_ppm=t.number("clock_drift_ppm", "a drift rate in ppm >= 0", low=0, default=100.0),
        clock_sync_interval_s=t.number("clock_sync_interval_s", "seconds > 0", low=0, low_open=True, default=0.5),
        max_clock_bound_s=t.number("max_clock_bound_s", "seconds > 0", low=0, low_open=True, default=0.005),
        node_timeout_s=t.number("node_timeout_s", "seconds > 0", low=0, low_open=True, default=1.0),
    )


@dataclass(frozen=True)
class Hardware:
    """What is plugged in where, and the geometry of the robot and the test field."""

    path: Path
    lab_name: str
    field_polygon: tuple[tuple[float, float], ...]
    robot_radius_m: float
    bar_radius_m: float
    lidars: tuple[LidarHardware, ...]
    natnet: NatNetHardware
    transport: TransportConfig | None = None  # the [transport] table, if there is one
    robots: tuple[RobotHardware, ...] = ()  # [[robots]]: several robots at once (none: natnet.robot_body alone)


@dataclass(frozen=True)
class LidarCalibration:
    lidar_id: str
    x_m: float
    y_m: float
    heading_rad: float
    position_uncertainty_m: float
    heading_uncertainty_rad: float
    bearing_bound_rad: float
    range_bound_m: float
    clock_offset_s: float


@dataclass(frozen=True)
class QRelaxedUpdate:
    """``[qrelaxed_update]``: the tracker trusts all but ``outliers`` of the last ``window_updates``
    lidar updates, or (``window_updates`` None, ``window = "each_lidar"``) of every lidar's latest
    update (Kieffer et al. 2000's q-relaxed AND over a window; docs/sivia.md)."""

    window_updates: int | None
    outliers: int


@dataclass(frozen=True)
class Calibration:
    """What the guarantee rests on: lidar poses with their uncertainty, noise bounds, v_max."""

    path: Path
    max_speed_mps: float
    lidars: tuple[LidarCalibration, ...]
    provenance: dict[str, Any]
    qrelaxed_update: QRelaxedUpdate | None = None  # absent: the plain update (every lidar update trusted)

    def lidar(self, lidar_id: str) -> LidarCalibration:
        return next(c for c in self.lidars if c.lidar_id == lidar_id)


class _Fields:
    """Typed access to one TOML table, naming ``file: table.field`` in every error."""

    def __init__(self, source: str, table: dict[str, Any], prefix: str) -> None:
        self.source, self.table, self.prefix = source, table, prefix
        self.known: set[str] = set()

    def finish(self) -> None:
        """Refuse keys that no one asked for (misspelt or unknown), naming the nearest known one."""
        for key in self.table:
            if key not in self.known:
                close = difflib.get_close_matches(key, sorted(self.known), n=1, cutoff=0.6)
                hint = f"did you mean {close[0]!r}?" if close else f"known keys: {', '.join(sorted(self.known))}"
                raise ConfigError(f"{self.source}: {self.prefix}{key}: unknown key; {hint}")

    def fail(self, key: str, expected: str, got: Any = None) -> ConfigError:
        self.known.add(key)
        where = f"{self.prefix}{key}"
        if got is None and key not in self.table:
            return ConfigError(f"{self.source}: {where}: missing; expected {expected}")
        return ConfigError(f"{self.source}: {where}: expected {expected}, got {got!r}")

    def get(self, key: str, default: Any = ..., expected: str = "a value") -> Any:
        self.known.add(key)
        if key not in self.table:
            if default is ...:
                raise self.fail(key, expected)
            return default
        return self.table[key]

    def text(self, key: str, default: Any = ..., pattern: str | None = None, expected: str = "a string") -> Any:
        value = self.get(key, default, expected)
        if value is None and default is None:
            return None
        if not isinstance(value, str) or not value or (pattern and not re.fullmatch(pattern, value)):
            raise self.fail(key, expected, value)
        return value

    def number(
        self, key: str, expected: str, low: float = -math.inf, low_open: bool = False, default: Any = ...
    ) -> float:
        value = self.get(key, default, expected)
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise self.fail(key, expected, value)
        if value < low or (low_open and value == low):
            raise self.fail(key, expected, value)
        return float(value)

    def choice(self, key: str, options: tuple[str, ...], default: Any = ...) -> str:
        value = self.get(key, default, "one of " + ", ".join(repr(o) for o in options))
        if value not in options:
            raise self.fail(key, "one of " + ", ".join(repr(o) for o in options), value)
        return value

    def table_of(self, key: str) -> _Fields:
        value = self.get(key, expected="a table")
        if not isinstance(value, dict):
            raise self.fail(key, "a table", value)
        return _Fields(self.source, value, f"{self.prefix}{key}.")

    def tables(self, key: str) -> list[_Fields]:
        value = self.get(key, expected="a non-empty array of tables ([[" + key + "]])")
        if not isinstance(value, list) or not value or not all(isinstance(v, dict) for v in value):
            raise self.fail(key, "a non-empty array of tables ([[" + key + "]])", value)
        return [_Fields(self.source, v, f"{self.prefix}{key}[{k}].") for k, v in enumerate(value)]


def _read(path: Path | str, text: str | None = None) -> tuple[str, dict[str, Any], Path]:
    """Parse a TOML file, or ``text`` said to come from ``path`` (e.g. a recording's copy)."""
    path = Path(path)
    source = str(path)
    if text is None:
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ConfigError(f"{source}: no such file") from None
        except OSError as e:
            raise ConfigError(f"{source}: cannot be read: {e.strerror}") from None
    try:
        return source, tomllib.loads(text), path
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{source}: not valid TOML: {e}") from None


def _unique_ids(items: list[_Fields]) -> list[str]:
    ids = []
    for f in items:
        lidar_id = f.text("id", pattern=r"[A-Za-z0-9_\-]+", expected="an id of letters, digits, '_' or '-'")
        if lidar_id in ids:
            raise f.fail("id", "an id not used by another lidar", lidar_id)
        ids.append(lidar_id)
    return ids


def load_hardware(path: Path | str, text: str | None = None) -> Hardware:
    source, data, path = _read(path, text)
    root = _Fields(source, data, "")
    lab = root.table_of("lab")
    field = lab.get("field")
    if (
        not isinstance(field, list)
        or len(field) < 3
        or not all(isinstance(p, list) and len(p) == 2 and all(isinstance(v, int | float) for v in p) for p in field)
    ):
        raise lab.fail("field", "a polygon of at least 3 [x_m, y_m] points", field)
    robot = root.table_of("robot")
    lidar_tables = root.tables("lidars")
    ids = _unique_ids(lidar_tables)
    lidars = []
    for lidar_id, f in zip(ids, lidar_tables, strict=True):
        port = f.text("port", expected="a device path (/dev/rplidar-1) or a pyserial URL (socket://host:port)")
        serial = f.text("serial", None, pattern=r"[0-9A-Fa-f]{32}", expected="the 32 hex digits GET_INFO returns")
        lidars.append(
            LidarHardware(
                lidar_id,
                port,
                serial.upper() if serial else None,
                f.choice("scan_mode", ("standard", "express"), "standard"),
            )
        )
        f.finish()
    nn = root.table_of("natnet")
    natnet = NatNetHardware(
        server=nn.text("server", expected="the Motive PC's address"),
        command_port=int(nn.number("command_port", "a UDP port (1-65535)", low=1, default=1510)),
        local_address=nn.text("local_address", None, expected="an interface address (0.0.0.0: all) or no entry"),
        multicast_group=nn.text("multicast_group", None, expected="a multicast address or no entry for unicast"),
        up_axis=nn.choice("up_axis", ("y", "z"), "y"),
        robot_body=nn.text("robot_body", expected="the name of the robot's rigid body in Motive"),
        data_port=int(nn.number("data_port", "a UDP port (1-65535)", low=1, default=1511)),
    )
    if natnet.command_port > 65535:
        raise nn.fail("command_port", "a UDP port (1-65535)", natnet.command_port)
    if natnet.data_port > 65535:
        raise nn.fail("data_port", "a UDP port (1-65535)", natnet.data_port)
    hardware = Hardware(
        path=path,
        lab_name=lab.text("name", "lab"),
        field_polygon=tuple((float(x), float(y)) for x, y in field),
        robot_radius_m=robot.number("radius_m", "a radius in metres >= 0", low=0),
        bar_radius_m=robot.number("marker_bar_radius_m", "a radius in metres > 0", low=0, low_open=True),
        lidars=tuple(lidars),
        natnet=natnet,
        transport=_transport(root),
        robots=_robots(root, robot.number("radius_m", "a radius in metres >= 0", low=0)),
    )
    for table in (nn, lab, robot, root):
        table.finish()
    return hardware


#: The q-relaxed update intersects C(k, k - q) subsets of its window per fold; past this many
#: (~75 us each on the lab's sets: 7.5 ms per fold) the live loop could not keep up (review 5).
MAX_QRELAXED_SUBSETS = 100


def _qrelaxed_update(root: _Fields, lidars: int) -> QRelaxedUpdate | None:
    """The optional ``[qrelaxed_update]`` table: ``window`` = "last_updates" (default, with
    ``window_updates`` = k >= 2) or "each_lidar"; ``outliers`` = q, 1 <= q < the window's size."""
    if "qrelaxed_update" not in root.table:
        root.known.add("qrelaxed_update")
        return None
    f = root.table_of("qrelaxed_update")
    kind = f.choice("window", ("last_updates", "each_lidar"), default="last_updates")
    if kind == "last_updates":
        size_text = "an integer >= 2 (the last lidar updates the tracker weighs)"
        size = f.get("window_updates", expected=size_text)
        if isinstance(size, bool) or not isinstance(size, int) or size < 2:
            raise f.fail("window_updates", size_text, size)
        window, bound = size, "window_updates - 1"
    else:
        if "window_updates" in f.table:
            raise f.fail("window_updates", 'no value with window = "each_lidar"', f.table["window_updates"])
        window, bound, size = None, "the number of lidars - 1", lidars
    expected = f"an integer from 1 to {bound} = {size - 1} (how many of them may be wrong)"
    outliers = f.get("outliers", expected=expected)
    if isinstance(outliers, bool) or not isinstance(outliers, int) or not 0 < outliers < size:
        raise f.fail("outliers", expected, outliers)
    subsets = math.comb(size, size - outliers)
    if subsets > MAX_QRELAXED_SUBSETS:
        raise ConfigError(f"{f.source}: {f.prefix}outliers: a window of {size} with {outliers} outliers means "
                          f"{subsets} subsets to intersect per fold, more than the loop can (at most "
                          f"{MAX_QRELAXED_SUBSETS}); choose a smaller window or fewer outliers")  # fmt: skip
    f.finish()
    return QRelaxedUpdate(window, outliers)


def load_calibration(path: Path | str, hardware: Hardware | None = None, text: str | None = None) -> Calibration:
    """Read a calibration; with ``hardware``, also check that it covers every lidar."""
    source, data, path = _read(path, text)
    root = _Fields(source, data, "")
    robot = root.table_of("robot")
    lidar_tables = root.tables("lidars")
    ids = _unique_ids(lidar_tables)
    lidars = []
    for lidar_id, f in zip(ids, lidar_tables, strict=True):
        bearing = f.number("bearing_bound_deg", "a positive angle in degrees below 90", low=0, low_open=True)
        if bearing >= 90:
            raise f.fail("bearing_bound_deg", "a positive angle in degrees below 90", bearing)
        lidars.append(
            LidarCalibration(
                lidar_id=lidar_id,
                x_m=f.number("x_m", "a coordinate in metres"),
                y_m=f.number("y_m", "a coordinate in metres"),
                heading_rad=math.radians(f.number("heading_deg", "an angle in degrees")),
                position_uncertainty_m=f.number("position_uncertainty_m", "a half-width in metres >= 0", low=0),
                heading_uncertainty_rad=math.radians(
                    f.number("heading_uncertainty_deg", "a half-width in degrees >= 0", low=0)
                ),
                bearing_bound_rad=math.radians(bearing),
                range_bound_m=f.number("range_bound_m", "a distance in metres > 0", low=0, low_open=True),
                clock_offset_s=f.number("clock_offset_s", "seconds (lidar clock minus OptiTrack clock)", default=0.0),
            )
        )
        f.finish()
    provenance = root.get("provenance", {}, "a table of notes on where the calibration comes from")
    if not isinstance(provenance, dict):
        raise root.fail("provenance", "a table of notes on where the calibration comes from", provenance)
    calibration = Calibration(
        path=path,
        max_speed_mps=robot.number("max_speed_mps", "a speed in m/s > 0", low=0, low_open=True),
        lidars=tuple(lidars),
        provenance=dict(provenance),
        qrelaxed_update=_qrelaxed_update(root, len(lidars)),
    )
    robot.finish()
    root.finish()
    if hardware is not None:
        missing = [h.lidar_id for h in hardware.lidars if h.lidar_id not in ids]
        if missing:
            raise ConfigError(
                f"{source}: lidars: no calibration for {', '.join(map(repr, missing))} "
                f"(listed in {hardware.path}); calibrate them or remove them from the hardware file"
            )
    return calibration


#: The project's folder (a checkout, or wherever hilloc is installed from).
PROJECT_ROOT = Path(__file__).resolve().parents[1]


def default_path(relative: str) -> Path:
    """``relative`` in the working directory if it is there, else in the project's folder
    if it is there, else ``relative`` as it is (its error then names it)."""
    here = Path(relative)
    if here.exists():
        return here
    project = PROJECT_ROOT / relative
    return project if project.exists() else here


def missing_ports(hardware: Hardware) -> list[str]:
    """Lidars whose port is a device path that does not exist right now (unplugged, or a
    udev rule not installed); pyserial URLs are not checked."""
    return [h.lidar_id for h in hardware.lidars if "://" not in h.port and not Path(h.port).exists()]
