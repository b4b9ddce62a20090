"""The X2's CAN network as a typed config: node IDs, scales, signs, offsets.

``models/x2_can.yaml`` holds the defaults with the CORC line each comes
from (CANOpenRobotController, docs/x2.md "Facts carried over"); a lab edits
a copy for its robot (homing offsets, gauge scale factors, channel). Loaded
with Drake's ``yaml_load_typed`` (unknown keys are an error) and checked
once, here: :func:`load_x2_config` raises :class:`~exo_drake.config.params.
ParamError` with one line naming the wrong field and its allowed range.

Conventions between CORC and the project (docs/x2.md "Signs and offsets"):
the project's joint angle is ``joint_sign * (CORC angle) - ...`` with CORC's
angle from its two drive/joint pairs and ``position_offset_rad`` (CORC's
homing offset q0); the project's backpack pitch theta0 is
``backpack_sign * (CORC backpack angle - backpack_upright_rad)``.
"""


import dataclasses as dc
import math
from pathlib import Path
from typing import List

from exo_drake.config.params import MODELS_DIR, ParamError, load_typed_yaml

DEFAULT_X2_FILE = MODELS_DIR / "x2_can.yaml"
NUM_JOINTS = 4
INTERFACES = ("socketcan", "udp_multicast", "virtual")


@dc.dataclass
class CanBus:
    """One python-can bus. ``udp_multicast``: ``channel`` is the IPv4
    group, ``port`` its port, ``hop_limit`` must stay 0 (nothing leaves the
    machine). ``virtual``: python-can's in-process bus (tests)."""

    interface: str = "socketcan"
    channel: str = "can0"
    bitrate: int = 1000000
    port: int = 43113
    hop_limit: int = 0


@dc.dataclass
class Drives:
    """The four Copley drives (CiA 402), joint order LH, LK, RH, RK."""

    node_ids: List[int] = dc.field(default_factory=lambda: [1, 2, 3, 4])
    # CORC JointDrivePairs [drivePosA, drivePosB, jointPosA_deg, jointPosB_deg]
    hip_pairs: List[float] = dc.field(
        default_factory=lambda: [250880.0, 0.0, 90.0, 0.0])
    knee_pairs: List[float] = dc.field(
        default_factory=lambda: [0.0, 250880.0, 0.0, -90.0])
    position_offset_rad: List[float] = dc.field(
        default_factory=lambda: [0.0, 0.0, 0.0, 0.0])
    motor_rated_torque: float = 0.319    # Nm
    reduction_ratio: float = 122.5
    velocity_per_count_s: float = 10.0   # drive velocity units per count/s
    torque_mode: int = 4                 # 0x6060 mode of operation
    digital_input_pdo: bool = True       # CORC's TPDO4 (0x219A)
    heartbeat_ms: int = 20               # 0x1017 producer time written
    sync_timeout: bool = True            # write 0x1006 (SYNC watchdog)


@dc.dataclass
class ForceSensors:
    """Fourier strain-gauge boards (and the two vertical GRF sensors)."""

    node_ids: List[int] = dc.field(default_factory=lambda: [17, 18, 19, 20])
    scale: List[float] = dc.field(
        default_factory=lambda: [-0.324, -0.1326, 0.326, -0.137])
    initial_offset: float = 1500.0       # raw counts before zeroing
    calibration_time: float = 2.0        # s of readings averaged
    heartbeat_ms: int = 0                # CORC configures none


@dc.dataclass
class GroundSensors:
    node_ids: List[int] = dc.field(default_factory=lambda: [33, 34])
    scale: List[float] = dc.field(default_factory=lambda: [1.0, 1.0])
    initial_offset: float = 1500.0
    heartbeat_ms: int = 0


@dc.dataclass
class Handle:
    node_id: int = 9
    e_stop_button: int = 0     # RED
    dead_man_button: int = 3   # GREEN
    heartbeat_ms: int = 0


@dc.dataclass
class Imu:
    """Technaid backpack IMU (its own protocol, not CANopen). ``enabled``
    false: the documented fallback (CORC's without an IMU): pitch upright,
    rate 0. ``channel`` empty: on the CANopen bus itself (simulation)."""

    enabled: bool = True
    channel: str = ""
    network_id: int = 141


@dc.dataclass
class Conventions:
    """Signs and offsets from CORC's conventions to the project's."""

    joint_sign: List[float] = dc.field(default_factory=lambda: [1.0] * 4)
    gauge_sign: List[float] = dc.field(default_factory=lambda: [1.0] * 4)
    backpack_upright_rad: float = math.pi / 2
    backpack_sign: float = 1.0
    backpack_rate_sign: float = 1.0
    grf_sign: List[float] = dc.field(default_factory=lambda: [1.0, 1.0])


@dc.dataclass
class Safety:
    """The bridge's own timing and ramp (docs/x2.md "Faults")."""

    ramp_in: float = 0.5            # s, 0 -> full torque after the dead-man
    ramp_out: float = 0.2           # s, full -> 0 after its release
    pdo_timeout_periods: int = 3    # missing this long -> zero torque
    heartbeat_timeout_factor: float = 2.5   # x the producer time
    pdo_deadline_fraction: float = 0.5      # of a period after SYNC (real time)
    command_wait_fraction: float = 0.8      # of a period after SYNC (real time)


@dc.dataclass
class X2Config:
    bus: CanBus = dc.field(default_factory=CanBus)
    master_node_id: int = 80
    drives: Drives = dc.field(default_factory=Drives)
    gauges: ForceSensors = dc.field(default_factory=ForceSensors)
    grf: GroundSensors = dc.field(default_factory=GroundSensors)
    handle: Handle = dc.field(default_factory=Handle)
    imu: Imu = dc.field(default_factory=Imu)
    conventions: Conventions = dc.field(default_factory=Conventions)
    safety: Safety = dc.field(default_factory=Safety)

    def node_names(self) -> dict[int, str]:
        """Node ID -> a name for messages ("node 3 (right hip drive)")."""
        joints = ("left hip", "left knee", "right hip", "right knee")
        names = {n: f"{j} drive" for n, j in zip(self.drives.node_ids, joints)}
        names.update({n: f"{j} strain gauge"
                      for n, j in zip(self.gauges.node_ids, joints)})
        names.update({n: f"{s} ground reaction sensor"
                      for n, s in zip(self.grf.node_ids, ("left", "right"))})
        names[self.handle.node_id] = "handle"
        return names


def _fail(field: str, msg: str) -> None:
    raise ParamError(f"{field}: {msg}")


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x)


def _list(field: str, v, n: int, ok, what: str) -> None:
    if not (isinstance(v, list) and len(v) == n):
        _fail(field, f"must be a list of {n}, got {v!r}")
    for i, x in enumerate(v):
        if not ok(x):
            _fail(f"{field}[{i}]", f"must be {what}, got {x!r}")


def _node(x) -> bool:
    return isinstance(x, int) and 1 <= x <= 127


def check_x2_config(c: X2Config) -> X2Config:
    """``c`` if every field is in range, else ParamError naming it."""
    b = c.bus
    if b.interface not in INTERFACES:
        _fail("bus.interface", f"must be one of {', '.join(INTERFACES)}, "
                               f"got {b.interface!r}")
    if not (isinstance(b.channel, str) and b.channel):
        _fail("bus.channel", f"must be a non-empty string, got {b.channel!r}")
    if b.bitrate not in (125000, 250000, 500000, 1000000):
        _fail("bus.bitrate", f"must be 125000, 250000, 500000 or 1000000, "
                             f"got {b.bitrate!r}")
    if not (isinstance(b.port, int) and 1024 <= b.port <= 65535):
        _fail("bus.port", f"must be in [1024, 65535], got {b.port!r}")
    if b.hop_limit != 0:
        _fail("bus.hop_limit", f"must be 0 (nothing may leave this machine), "
                               f"got {b.hop_limit!r}")
    if not _node(c.master_node_id):
        _fail("master_node_id", f"must be in [1, 127], got {c.master_node_id!r}")
    d = c.drives
    _list("drives.node_ids", d.node_ids, 4, _node, "a node ID in [1, 127]")
    for name in ("hip_pairs", "knee_pairs"):
        v = getattr(d, name)
        _list(f"drives.{name}", v, 4, _finite, "finite")
        if v[0] == v[1] or v[2] == v[3]:
            _fail(f"drives.{name}", "the two drive counts and the two joint "
                                    f"angles must differ, got {v!r}")
    _list("drives.position_offset_rad", d.position_offset_rad, 4,
          lambda x: _finite(x) and abs(x) <= 2 * math.pi, "in [-2 pi, 2 pi]")
    for name, lo, hi in (("motor_rated_torque", 1e-3, 10.0),
                         ("reduction_ratio", 1.0, 1000.0),
                         ("velocity_per_count_s", 1e-3, 1e3)):
        v = getattr(d, name)
        if not (_finite(v) and lo <= v <= hi):
            _fail(f"drives.{name}", f"must be in [{lo:g}, {hi:g}], got {v!r}")
    if d.torque_mode not in (4, 10):
        _fail("drives.torque_mode", "must be 4 (profile torque) or 10 "
                                    f"(cyclic synchronous torque), got "
                                    f"{d.torque_mode!r}")
    g = c.gauges
    _list("gauges.node_ids", g.node_ids, 4, _node, "a node ID in [1, 127]")
    _list("gauges.scale", g.scale, 4,
          lambda x: _finite(x) and 1e-4 <= abs(x) <= 10,
          "a finite scale with 1e-4 <= |scale| <= 10 Nm/count")
    if not (_finite(g.calibration_time) and 0.1 <= g.calibration_time <= 30):
        _fail("gauges.calibration_time",
              f"must be in [0.1, 30] s, got {g.calibration_time!r}")
    gr = c.grf
    _list("grf.node_ids", gr.node_ids, 2, _node, "a node ID in [1, 127]")
    _list("grf.scale", gr.scale, 2,
          lambda x: _finite(x) and 1e-4 <= abs(x) <= 100,
          "a finite scale with 1e-4 <= |scale| <= 100 N/count")
    for field, v in (("gauges.initial_offset", g.initial_offset),
                     ("grf.initial_offset", gr.initial_offset)):
        if not (_finite(v) and abs(v) < 2 ** 31):
            _fail(field, f"must be a finite int32 count, got {v!r}")
    h = c.handle
    if not _node(h.node_id):
        _fail("handle.node_id", f"must be in [1, 127], got {h.node_id!r}")
    for name in ("e_stop_button", "dead_man_button"):
        v = getattr(h, name)
        if v not in (0, 1, 2, 3):
            _fail(f"handle.{name}", "must be 0 (red), 1 (blue), 2 (yellow) or "
                                    f"3 (green), got {v!r}")
    if h.e_stop_button == h.dead_man_button:
        _fail("handle.dead_man_button", "must differ from e_stop_button")
    for field, v in (("drives.heartbeat_ms", d.heartbeat_ms),
                     ("gauges.heartbeat_ms", g.heartbeat_ms),
                     ("grf.heartbeat_ms", gr.heartbeat_ms),
                     ("handle.heartbeat_ms", h.heartbeat_ms)):
        if not (isinstance(v, int) and 0 <= v <= 1000):
            _fail(field, f"must be an integer in [0, 1000] ms (0 = none), "
                         f"got {v!r}")
    if not (isinstance(c.imu.network_id, int) and 0 <= c.imu.network_id <= 0x7FF - 16):
        _fail("imu.network_id", f"must be in [0, 2031], got {c.imu.network_id!r}")
    ids = [*d.node_ids, *g.node_ids, *gr.node_ids, h.node_id, c.master_node_id]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        _fail("node_ids", f"every node ID must be unique, {dup} repeated")
    cv = c.conventions
    sign = ("+1 or -1", lambda x: x in (1, -1, 1.0, -1.0))
    _list("conventions.joint_sign", cv.joint_sign, 4, sign[1], sign[0])
    _list("conventions.gauge_sign", cv.gauge_sign, 4, sign[1], sign[0])
    _list("conventions.grf_sign", cv.grf_sign, 2, sign[1], sign[0])
    for name in ("backpack_sign", "backpack_rate_sign"):
        if not sign[1](getattr(cv, name)):
            _fail(f"conventions.{name}", f"must be +1 or -1, got "
                                         f"{getattr(cv, name)!r}")
    if not (_finite(cv.backpack_upright_rad)
            and abs(cv.backpack_upright_rad) <= 2 * math.pi):
        _fail("conventions.backpack_upright_rad",
              f"must be in [-2 pi, 2 pi], got {cv.backpack_upright_rad!r}")
    s = c.safety
    for name, lo, hi in (("ramp_in", 0.0, 10.0), ("ramp_out", 0.0, 10.0),
                         ("heartbeat_timeout_factor", 1.1, 10.0),
                         ("pdo_deadline_fraction", 0.05, 0.95),
                         ("command_wait_fraction", 0.05, 0.95)):
        v = getattr(s, name)
        if not (_finite(v) and lo <= v <= hi):
            _fail(f"safety.{name}", f"must be in [{lo:g}, {hi:g}], got {v!r}")
    if not (isinstance(s.pdo_timeout_periods, int)
            and 1 <= s.pdo_timeout_periods <= 100):
        _fail("safety.pdo_timeout_periods",
              f"must be an integer in [1, 100], got {s.pdo_timeout_periods!r}")
    if s.pdo_deadline_fraction >= s.command_wait_fraction:
        _fail("safety.pdo_deadline_fraction",
              "must be below safety.command_wait_fraction")
    return c


def load_x2_config(path: str | Path | None = None, *,
                   text: str | None = None) -> X2Config:
    """The X2 network config of ``path`` (default ``models/x2_can.yaml``)
    or of the YAML ``text``, checked (ParamError naming the field)."""
    if text is None:
        path = Path(path) if path is not None else DEFAULT_X2_FILE
        if not path.is_file():
            raise ParamError(f"x2 config: {path} does not exist")
    where = "x2 config" + (f" {path}" if text is None else "")
    try:
        c = load_typed_yaml(X2Config, path=path if text is None else None,
                            text=text, defaults=X2Config())
    except ValueError as e:
        raise ParamError(f"{where}: {e}") from e
    try:
        return check_x2_config(c)
    except ParamError as e:
        raise ParamError(f"{where}: {e}") from e
