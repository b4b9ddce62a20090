"""The bridge's CANopen master: start-up, one SYNC cycle's I/O, shutdown.

Built on python-canopen (``Network``, ``RemoteNode``, its SDO client, PDO
configuration and NMT) over a python-can bus. Start-up, CORC's sequence
with checks (docs/x2.md "Start-up"):

1. NMT pre-operational (CORC ``CopleyDrive::init``); every drive answers
   an SDO read of 0x1000, else one line naming the node;
2. each drive's four TPDOs (every SYNC) and four RPDOs (on receipt) written
   by SDO as CORC's ``Drive::initPDOs`` and read back, any difference an
   error naming the node and the object; the heartbeat producer time
   (0x1017), the SYNC period (0x1006) and mode of operation 4 (0x6060,
   checked on 0x6061);
3. NMT operational; then cycles: SYNC, the PDOs of the cycle collected
   (:meth:`X2Master.collect`), torques written (:meth:`X2Master.write`).

The cyclic frames are taken by the network's receive thread into the
current :class:`~exo_drake.hardware.x2.monitor.Cycle` (on time until the
cycle's deadline, late after it); the main thread decodes them.
"""

from __future__ import annotations

import struct
import threading
import time

import can
import canopen
import numpy as np
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from exo_drake.hardware.x2 import cia402
from exo_drake.hardware.x2 import od as x2od
from exo_drake.hardware.x2.canbus import (IMU_POLL_ID, IMU_REPLY_OFFSET,
                                          open_can_bus)
from exo_drake.hardware.x2.config import X2Config
from exo_drake.hardware.x2.monitor import Cycle
from exo_drake.hardware.x2.units import IMU_FRAME, Units

_I32x2 = struct.Struct("<ii")
_U8x4 = struct.Struct("<BBBB")
_I16 = struct.Struct("<h")
_U16 = struct.Struct("<H")


class StartupError(RuntimeError):
    """A node is missing or refuses its configuration (one line)."""


class _ErrorFrames(can.Listener):
    def __init__(self, master: "X2Master") -> None:
        self.master = master

    def on_message_received(self, msg: can.Message) -> None:
        if msg.is_error_frame:
            self.master._on_error_frame(msg.arbitration_id)


class X2Master:
    """The X2's network from the bridge's side (module doc)."""

    def __init__(self, config: X2Config, *, bus: can.BusABC | None = None,
                 period: float, sdo_timeout: float = 0.5) -> None:
        self.config = config
        self.period = period
        self.units = Units(config)
        self.names = config.node_names()
        self.bus = bus if bus is not None else open_can_bus(config.bus)
        self.network = canopen.Network(self.bus)
        self.network.listeners.append(_ErrorFrames(self))
        d = config.drives
        self.drives = [self.network.add_node(n, x2od.drive_od(n))
                       for n in d.node_ids]
        for node in self.drives:
            node.sdo.RESPONSE_TIMEOUT = sdo_timeout
        self._lock = threading.Lock()
        self._all_in = threading.Event()
        self._marker = threading.Event()
        self._accepting = False
        self._paced = False
        self._cycle = Cycle(k=-1, time=0.0)
        self._time = 0.0
        self.latest: dict = {}
        self.expected: dict = {}
        self._imu_bytes = bytearray()
        self._keys: dict[int, tuple] = {}
        n_tpdo = 4 if d.digital_input_pdo else 3
        for i, n in enumerate(d.node_ids):
            for p in range(n_tpdo):
                self._keys[x2od.TPDO_BASE[p] + n] = ("drive", i, p + 1)
        for i, n in enumerate(config.gauges.node_ids):
            self._keys[0x180 + n] = ("gauge", i)
        for i, n in enumerate(config.grf.node_ids):
            self._keys[0x180 + n] = ("grf", i)
        self._keys[0x180 + config.handle.node_id] = ("handle",)
        for cob, key in self._keys.items():
            self.expected[key] = cob & 0x7F
            self.network.subscribe(cob, self._on_pdo)
        self.imu = config.imu.enabled
        self._imu_bus = None
        if self.imu:
            self.expected[("imu",)] = 0
            reply = config.imu.network_id + IMU_REPLY_OFFSET
            if config.imu.channel:
                self._imu_bus = open_can_bus(
                    type(config.bus)(interface=config.bus.interface,
                                     channel=config.imu.channel,
                                     port=config.bus.port + 1))
                self._imu_notifier = can.Notifier(self._imu_bus, [
                    _Forward(self._on_imu, reply)], 0.1)
            else:
                self.network.subscribe(reply, self._on_imu)
        self.heartbeat_ms = {}
        for nodes, ms in ((d.node_ids, d.heartbeat_ms),
                          (config.gauges.node_ids, config.gauges.heartbeat_ms),
                          (config.grf.node_ids, config.grf.heartbeat_ms),
                          ([config.handle.node_id], config.handle.heartbeat_ms)):
            for n in nodes:
                self.network.subscribe(x2od.EMCY_BASE + n, self._on_emcy)
                if ms > 0:
                    self.heartbeat_ms[n] = ms
                    self.network.subscribe(x2od.HEARTBEAT_BASE + n,
                                           self._on_heartbeat)
        self.network.subscribe(x2od.TIME_COB, self._on_marker)
        self.network.connect()
        self.controlword = [cia402.DISABLE_VOLTAGE] * 4
        self.gauge_offset = np.full(4, float(config.gauges.initial_offset))
        self.grf_offset = np.full(2, float(config.grf.initial_offset))
        self.sync_count = 0

    # -- receive thread ----------------------------------------------------
    def _on_pdo(self, can_id, data, timestamp) -> None:
        key = self._keys[can_id]
        with self._lock:
            self.latest[key] = bytes(data)
            if self._accepting:
                self._cycle.on_time.add(key)
                if len(self._cycle.on_time) == len(self.expected):
                    self._all_in.set()
            else:
                self._cycle.late.add(key)

    def _on_imu(self, can_id, data, timestamp) -> None:
        with self._lock:
            self._imu_bytes += bytes(data)
            if len(self._imu_bytes) >= IMU_FRAME.size:
                self.latest[("imu",)] = bytes(self._imu_bytes[:IMU_FRAME.size])
                self._imu_bytes.clear()
                if self._accepting:
                    self._cycle.on_time.add(("imu",))
                    if len(self._cycle.on_time) == len(self.expected):
                        self._all_in.set()
                else:
                    self._cycle.late.add(("imu",))

    def _on_heartbeat(self, can_id, data, timestamp) -> None:
        with self._lock:
            self._cycle.heartbeats[can_id - x2od.HEARTBEAT_BASE] = (
                self._time, data[0] & 0x7F if data else -1)

    def _on_emcy(self, can_id, data, timestamp) -> None:
        code = int.from_bytes(bytes(data[:2]), "little") if data else 0
        with self._lock:
            self._cycle.emcy.append((can_id - x2od.EMCY_BASE, code, self._time))

    def _on_error_frame(self, can_id: int) -> None:
        with self._lock:
            self._cycle.error_frames.append(int(can_id))

    def _on_marker(self, can_id, data, timestamp) -> None:
        with self._lock:     # what comes after the marker is late
            if self._paced:
                self._accepting = False
        self._marker.set()

    # -- start-up ------------------------------------------------------------
    def _sdo(self, node, what: str, fn):
        try:
            return fn()
        except (SdoAbortedError, SdoCommunicationError, canopen.SdoError) as e:
            raise StartupError(f"node {node.id} ({self.names[node.id]}): "
                               f"{what}: {e}") from e

    def start(self) -> None:
        """Steps 1-3 of the module doc (raises StartupError, one line)."""
        self.network.nmt.state = "PRE-OPERATIONAL"
        time.sleep(0.05)
        d = self.config.drives
        for node in self.drives:
            self._sdo(node, "no answer to an SDO read of 0x1000",
                      lambda: node.sdo[0x1000].raw)
            self._configure_pdos(node)
            self._sdo(node, "writing 0x1017 (heartbeat producer time)",
                      lambda: setattr(node.sdo[x2od.HEARTBEAT_PRODUCER], "raw",
                                      d.heartbeat_ms))
            if d.sync_timeout:
                us = int(round(self.period * 1e6))
                self._sdo(node, "writing 0x1006 (communication cycle period)",
                          lambda: setattr(node.sdo[x2od.CYCLE_PERIOD], "raw", us))
            self._sdo(node, "writing 0x6060 (mode of operation)",
                      lambda: setattr(node.sdo[x2od.MODE_OF_OPERATION], "raw",
                                      d.torque_mode))
            mode = self._sdo(node, "reading 0x6061 (mode display)",
                             lambda: node.sdo[x2od.MODE_DISPLAY].raw)
            if mode != d.torque_mode:
                raise StartupError(f"node {node.id} ({self.names[node.id]}): "
                                   f"mode of operation {mode}, expected "
                                   f"{d.torque_mode} (torque)")
        self.network.nmt.state = "OPERATIONAL"

    def _configure_pdos(self, node) -> None:
        n_tpdo = 4 if self.config.drives.digital_input_pdo else 3
        for kind, maps, table, base, trans in (
                ("TPDO", node.tpdo, x2od.DRIVE_TPDOS, x2od.TPDO_BASE,
                 x2od.TPDO_EVERY_SYNC),
                ("RPDO", node.rpdo, x2od.DRIVE_RPDOS, x2od.RPDO_BASE,
                 x2od.RPDO_ON_RECEIPT)):
            for n, entries in table.items():
                m = maps[n]
                m.clear()
                for idx, sub in entries:
                    m.add_variable(idx, sub)
                m.cob_id = base[n - 1] + node.id
                m.trans_type = trans
                m.enabled = kind == "RPDO" or n <= n_tpdo
                self._sdo(node, f"writing {kind}{n}", m.save)
            self._sdo(node, f"reading back the {kind}s", maps.read)
            for n, entries in table.items():
                m = maps[n]
                got = [(v.index, v.subindex) for v in m.map]
                want = list(entries)
                on = kind == "RPDO" or n <= n_tpdo
                if on and (got != want or m.cob_id != base[n - 1] + node.id
                           or m.trans_type != trans or not m.enabled):
                    raise StartupError(
                        f"node {node.id} ({self.names[node.id]}): {kind}{n} "
                        f"reads back as COB-ID 0x{m.cob_id or 0:X}, type "
                        f"{m.trans_type}, map {got}, expected "
                        f"0x{base[n - 1] + node.id:X}, {trans}, {want}")
        for m in list(node.tpdo.map.values()) + list(node.rpdo.map.values()):
            # the cyclic frames are the master's own subscriptions
            if m.cob_id is not None:
                try:
                    self.network.unsubscribe(m.cob_id, m.on_message)
                except (KeyError, ValueError):
                    pass

    # -- one cycle -------------------------------------------------------------
    def begin(self, k: int, t: float, *, paced: bool = False) -> float:
        """Start cycle ``k`` (clock ``t``): SYNC (and the IMU poll) sent;
        returns the wall time of the SYNC. ``paced``: the cycle ends at the
        simulated robot's marker."""
        with self._lock:
            self._paced = paced
            self._cycle = Cycle(k=k, time=t)
            self._time = t
            self._accepting = True
            self._all_in.clear()
            self._marker.clear()
        t_sync = time.perf_counter()
        try:
            self.network.send_message(x2od.SYNC_COB, b"")
            if self.imu:
                bus = self._imu_bus or self.bus
                bus.send(can.Message(arbitration_id=IMU_POLL_ID, data=b"",
                                     is_extended_id=False))
        except can.CanError as e:
            self._cycle.send_failed = f"SYNC not sent: {e}"
        self.sync_count += 1
        return t_sync

    def collect(self, timeout: float, *, paced: bool) -> Cycle:
        """Wait for the cycle's process data: until all of it arrived (or,
        ``paced``, the simulated robot's cycle marker) or ``timeout``
        seconds; what comes after is late."""
        (self._marker if paced else self._all_in).wait(timeout)
        with self._lock:
            self._accepting = False
            return self._cycle

    def values(self) -> dict:
        """The newest process data of every node, decoded (SI, project
        signs; held where nothing new arrived)."""
        u, lat = self.units, self.latest
        n = 4
        status = np.zeros(n, int)
        counts = np.zeros(n)
        vel = np.zeros(n)
        tor = np.zeros(n)
        for i in range(n):
            if (b := lat.get(("drive", i, 1))) is not None:
                status[i] = _U16.unpack_from(b)[0]
            if (b := lat.get(("drive", i, 2))) is not None:
                counts[i], vel[i] = _I32x2.unpack_from(b)
            if (b := lat.get(("drive", i, 3))) is not None:
                tor[i] = _I16.unpack_from(b)[0]
        raw_g = np.array([_I32x2.unpack_from(lat[("gauge", i)])[0]
                          if ("gauge", i) in lat else self.gauge_offset[i]
                          for i in range(4)], float)
        raw_f = np.array([_I32x2.unpack_from(lat[("grf", i)])[0]
                          if ("grf", i) in lat else self.grf_offset[i]
                          for i in range(2)], float)
        buttons = (_U8x4.unpack_from(lat[("handle",)]) if ("handle",) in lat
                   else (0, 0, 0, 0))
        if self.imu and ("imu",) in lat:
            f = IMU_FRAME.unpack(lat[("imu",)])
            pitch, rate = u.decode_backpack(f[:4], f[4:])
        else:
            pitch, rate = 0.0, 0.0     # CORC without an IMU: upright, at rest
        fz = u.decode_grf(raw_f, self.grf_offset)
        h = self.config.handle
        return {"joint_position": u.decode_position(counts),
                "joint_velocity": u.decode_velocity(vel),
                "joint_torque_measured": u.decode_gauges(raw_g,
                                                         self.gauge_offset),
                "backpack_pitch": np.array([pitch]),
                "backpack_rate": np.array([rate]),
                "grf_left": np.array([0.0, fz[0]]),
                "grf_right": np.array([0.0, fz[1]]),
                "torque_actual": u.decode_torque(tor),
                "statusword": status,
                "raw_gauges": raw_g, "raw_grf": raw_f,
                "dead_man": bool(buttons[h.dead_man_button] == 1),
                "e_stop": bool(buttons[h.e_stop_button] == 1)}

    def write(self, torque: np.ndarray) -> np.ndarray:
        """Target torques to the four drives (RPDO4); the drive units
        written. A failed send is reported on the next cycle (bus-off)."""
        units = self.units.encode_torque(torque)
        try:
            for node, x in zip(self.drives, units):
                self.network.send_message(x2od.RPDO_BASE[3] + node.id,
                                          _I16.pack(int(x)))
        except can.CanError as e:
            with self._lock:
                self._cycle.send_failed = f"torque not sent: {e}"
        return units

    def set_controlword(self, words) -> None:
        """Controlwords (RPDO1) to the drives whose word changed."""
        try:
            for i, (node, w) in enumerate(zip(self.drives, words)):
                if w != self.controlword[i]:
                    self.network.send_message(x2od.RPDO_BASE[0] + node.id,
                                              _U16.pack(int(w)))
                    self.controlword[i] = int(w)
        except can.CanError as e:
            with self._lock:
                self._cycle.send_failed = f"controlword not sent: {e}"

    def resend_controlword(self) -> None:
        words = list(self.controlword)
        self.controlword = [-1] * 4
        self.set_controlword(words)

    def shutdown(self) -> None:
        """NMT pre-operational and the network closed."""
        try:
            self.network.nmt.state = "PRE-OPERATIONAL"
        except can.CanError:
            pass
        self.network.disconnect()
        if self._imu_bus is not None:
            self._imu_notifier.stop()
            self._imu_bus.shutdown()


class _Forward(can.Listener):
    """Frames with one ID from a second bus (the IMU's) to a callback."""

    def __init__(self, callback, can_id: int) -> None:
        self.callback, self.can_id = callback, can_id

    def on_message_received(self, msg: can.Message) -> None:
        if msg.arbitration_id == self.can_id and not msg.is_error_frame:
            self.callback(msg.arbitration_id, msg.data, msg.timestamp)
