"""The simulated X2 CAN network: the robot's nodes as python-canopen
``LocalNode``s with the object dictionaries of :mod:`~exo_drake.hardware.x2.od`.

Each node answers SDO (its configuration, written by the bridge), follows
NMT, sends its heartbeat (python-canopen's producer, 0x1017) and EMCY; on
each SYNC the simulated robot (:mod:`~exo_drake.hardware.x2.sim_x2`) hands
it the station's readings and it sends its TPDOs with the mapping the
master configured (read from its own dictionary when it goes operational).
The drives run the CiA 402 state machine of :mod:`~exo_drake.hardware.x2.
cia402` on the controlword of RPDO1 and apply the target torque of RPDO4
only in "operation enabled" (else zero); a drive given a SYNC period
(0x1006) faults when no SYNC came for 1.5 of it (EMCY 0x8100).

Switchable faults (:class:`NodeFaults`, set by the robot loop): a node's
heartbeat stops; a drive raises EMCY (0x2310, to FAULT; the error reset
EMCY 0x0000 when the fault clears, the drive staying in FAULT until the
master resets it); a node's frames are dropped or sent late (after the
cycle's marker); the bus goes off (an error frame with CAN_ERR_BUSOFF to
the master, nothing passes either way, then CAN_ERR_RESTARTED).
"""

from __future__ import annotations

import dataclasses as dc
import struct
import threading

import can
import canopen
import numpy as np

from exo_drake.hardware.x2 import cia402
from exo_drake.hardware.x2 import od as x2od
from exo_drake.hardware.x2.canbus import IMU_POLL_ID, IMU_REPLY_OFFSET
from exo_drake.hardware.x2.config import X2Config
from exo_drake.hardware.x2.monitor import CAN_ERR_BUSOFF, CAN_ERR_RESTARTED
from exo_drake.hardware.x2.units import Units

EMCY_OVERCURRENT = 0x2310
EMCY_SYNC_LOST = 0x8100
IMU_POLL_WAIT = 0.05      # s of wall time
_I16 = struct.Struct("<h")
_U16 = struct.Struct("<H")


@dc.dataclass
class NodeFaults:
    """Faults active this cycle (node IDs)."""

    heartbeat_stopped: set = dc.field(default_factory=set)
    emcy: set = dc.field(default_factory=set)
    dropped: set = dc.field(default_factory=set)
    late: set = dc.field(default_factory=set)
    bus_off: bool = False
    dead_man_released: bool = False
    e_stop_pressed: bool = False


class _Drive:
    def __init__(self, node: canopen.LocalNode) -> None:
        self.node = node
        self.state = cia402.DriveState.SWITCH_ON_DISABLED
        self.controlword = 0
        self.target = 0           # drive units, newest RPDO4
        self.torque_frames = 0    # RPDO4 frames since the last SYNC
        self.missed_syncs = 0
        self.in_emcy = False


class SimX2Network:
    """The X2's nodes on ``bus`` (module doc)."""

    def __init__(self, config: X2Config, *, bus: can.BusABC) -> None:
        self.config = config
        self.units = Units(config)
        self.bus = bus
        self.network = canopen.Network(bus)
        self._lock = threading.Lock()
        self.sync_event = threading.Event()
        self.torques_in = threading.Event()
        self.wake = threading.Event()       # either of the two
        self.syncs = 0
        self.imu_polled = threading.Event()
        self.faults = NodeFaults()
        self._was_bus_off = False
        d = config.drives
        self.drives = []
        for n in d.node_ids:
            node = canopen.LocalNode(n, x2od.drive_od(n))
            self.network.add_node(node)
            dr = _Drive(node)
            node.add_read_callback(self._reader(dr))
            node.add_write_callback(self._own_heartbeat(node))
            self.drives.append(dr)
        self.boards = {}
        for n in (*config.gauges.node_ids, *config.grf.node_ids):
            self.boards[n] = canopen.LocalNode(n, x2od.sensor_od(n))
            self.network.add_node(self.boards[n])
        h = config.handle.node_id
        self.boards[h] = canopen.LocalNode(h, x2od.handle_od(h))
        self.network.add_node(self.boards[h])
        for n, board in self.boards.items():
            board.add_write_callback(self._own_heartbeat(board))
        self.clock = 0.0                    # SYNCs x period: the nodes' clock
        self._last_hb: dict[int, float] = {}
        self.nodes = {**{dr.node.id: dr.node for dr in self.drives},
                      **self.boards}
        for dr in self.drives:
            n = dr.node.id
            self.network.subscribe(x2od.RPDO_BASE[0] + n, self._on_controlword)
            self.network.subscribe(x2od.RPDO_BASE[3] + n, self._on_torque)
        self.network.subscribe(x2od.SYNC_COB, self._on_sync)
        self.network.subscribe(IMU_POLL_ID, self._on_imu_poll)
        self._by_id = {dr.node.id: dr for dr in self.drives}
        self.network.connect()
        for node in self.nodes.values():
            node.nmt.state = "PRE-OPERATIONAL"
        self._tpdo_formats: dict[int, list] = {}
        for n, ms in ((n, config.gauges.heartbeat_ms)
                      for n in config.gauges.node_ids):
            self._set_heartbeat(n, ms)
        for n in config.grf.node_ids:
            self._set_heartbeat(n, config.grf.heartbeat_ms)
        self._set_heartbeat(h, config.handle.heartbeat_ms)

    def _set_heartbeat(self, n: int, ms: int) -> None:
        if ms > 0:
            self.nodes[n].sdo[x2od.HEARTBEAT_PRODUCER].raw = ms

    @staticmethod
    def _own_heartbeat(node):
        """python-canopen starts a wall-clock heartbeat thread on a write of
        0x1017; the simulated nodes beat on the SYNC clock instead
        (:meth:`send_heartbeats`), so that paced runs keep their timing."""
        def on_write(index, subindex, od, data):
            if index == x2od.HEARTBEAT_PRODUCER:
                node.nmt.stop_heartbeat()
        return on_write

    def send_heartbeats(self, period: float) -> None:
        """Advance the nodes' clock by a period; send the heartbeats due."""
        self.clock += period
        f = self.faults
        for n, node in self.nodes.items():
            data = node.data_store.get(x2od.HEARTBEAT_PRODUCER, {}).get(0)
            ms = struct.unpack("<H", data)[0] if data else 0
            if not ms or n in f.heartbeat_stopped or n in f.dropped or f.bus_off:
                continue
            if self.clock - self._last_hb.get(n, -1e9) >= ms * 1e-3 - 1e-9:
                self._last_hb[n] = self.clock
                self.network.send_message(x2od.HEARTBEAT_BASE + n,
                                          bytes([node.nmt._state]))

    def _reader(self, dr: _Drive):
        """SDO reads of a drive's live objects: the mode display mirrors the
        mode of operation written, the statusword the drive's state."""
        def read(index, subindex, od):
            if index == x2od.MODE_DISPLAY:
                data = dr.node.data_store.get(x2od.MODE_OF_OPERATION, {}).get(0)
                return struct.unpack("<b", data)[0] if data else 0
            if index == x2od.STATUSWORD:
                return cia402.statusword(dr.state)
            return None
        return read

    # -- receive thread ------------------------------------------------------
    def _on_sync(self, can_id, data, timestamp) -> None:
        with self._lock:
            self.syncs += 1
        self.sync_event.set()
        self.wake.set()

    def _on_controlword(self, can_id, data, timestamp) -> None:
        if self.faults.bus_off:
            return
        dr = self._by_id[can_id - x2od.RPDO_BASE[0]]
        word = _U16.unpack_from(bytes(data))[0]
        with self._lock:
            dr.state = cia402.transition(dr.state, word, dr.controlword)
            if dr.in_emcy and dr.state != cia402.DriveState.FAULT:
                dr.state = cia402.DriveState.FAULT   # the cause persists
            dr.controlword = word

    def _on_torque(self, can_id, data, timestamp) -> None:
        if self.faults.bus_off:
            return
        dr = self._by_id[can_id - x2od.RPDO_BASE[3]]
        with self._lock:
            dr.target = _I16.unpack_from(bytes(data))[0]
            dr.torque_frames += 1
            if all(d.torque_frames for d in self.drives):
                self.torques_in.set()
                self.wake.set()

    def _on_imu_poll(self, can_id, data, timestamp) -> None:
        if not self.faults.bus_off:
            self.imu_polled.set()

    # -- the robot loop's calls ----------------------------------------------
    def take_sync(self) -> int:
        """Consume the SYNCs received (count) and count a drive's missed
        SYNCs during a bus-off."""
        with self._lock:
            n, self.syncs = self.syncs, 0
            self.sync_event.clear()
            for dr in self.drives:
                dr.torque_frames = 0
            self.torques_in.clear()
        return n

    def operational(self) -> bool:
        return all(node.nmt.state == "OPERATIONAL"
                   for node in self.nodes.values())

    def all_enabled(self) -> bool:
        return all(dr.state == cia402.DriveState.OPERATION_ENABLED
                   for dr in self.drives)

    def applied_units(self) -> np.ndarray:
        """Target torque of each drive in drive units, 0 unless enabled."""
        with self._lock:
            return np.array([dr.target if dr.state
                             == cia402.DriveState.OPERATION_ENABLED else 0
                             for dr in self.drives])

    def applied_torque(self) -> np.ndarray:
        return self.units.decode_torque(self.applied_units())

    def drive_states(self) -> list:
        return [int(dr.state) for dr in self.drives]

    def apply_faults(self, f: NodeFaults, period: float) -> None:
        """Switch this cycle's faults on or off (module doc)."""
        old = self.faults
        if f.bus_off and not old.bus_off:
            self._error_frame(CAN_ERR_BUSOFF)
        self.faults = f
        if old.bus_off and not f.bus_off:
            self._error_frame(CAN_ERR_RESTARTED)
        for dr in self.drives:
            n = dr.node.id
            if n in f.emcy and not dr.in_emcy:
                with self._lock:
                    dr.in_emcy = True
                    dr.state = cia402.DriveState.FAULT
                if not f.bus_off:
                    dr.node.emcy.send(EMCY_OVERCURRENT, 0x03)
            elif dr.in_emcy and n not in f.emcy:
                dr.in_emcy = False
                if not f.bus_off:
                    dr.node.emcy.reset()
        if f.bus_off:
            us = [dr.node.sdo[x2od.CYCLE_PERIOD].raw for dr in self.drives]
            for dr, u in zip(self.drives, us):
                dr.missed_syncs += 1
                if u and dr.missed_syncs * period * 1e6 > 1.5 * u:
                    with self._lock:
                        dr.state = cia402.DriveState.FAULT
        else:
            for dr in self.drives:
                dr.missed_syncs = 0

    def _error_frame(self, can_id: int) -> None:
        self.bus.send(can.Message(arbitration_id=can_id, is_error_frame=True,
                                  is_extended_id=False, data=bytes(8)))

    def load_pdo_maps(self) -> None:
        """Each node's TPDO layout, as configured (drives: by the master's
        SDO writes, read from the node's own dictionary; boards: CORC's)."""
        for dr in self.drives:
            dr.node.tpdo.read()
            fmts = []
            for m in dr.node.tpdo.map.values():
                if m.enabled and m.cob_id:
                    types = [v.od.data_type for v in m.map]
                    fmts.append((m.cob_id, [(v.index, v.subindex) for v in
                                            m.map], x2od.struct_format(types)))
            self._tpdo_formats[dr.node.id] = fmts

    def send_cycle(self, values: dict, *, hanging: bool,
                   dead_man: bool) -> list:
        """The TPDOs of every node for the readings ``values`` (the
        station's SENSOR_PORTS at t_k); ``hanging``: before the drives are
        enabled the boards read an unloaded exo. Returns the frames held
        back for after the cycle's marker (late nodes)."""
        f, u = self.faults, self.units
        if f.bus_off:
            return []
        late: list = []
        applied = self.applied_units()
        data = {x2od.POSITION_ACTUAL: u.encode_position(values["joint_position"]),
                x2od.VELOCITY_ACTUAL: u.encode_velocity(values["joint_velocity"]),
                x2od.TORQUE_ACTUAL: applied,
                x2od.COPLEY_INPUT_PINS: np.zeros(4, int)}
        with self._lock:
            words = [cia402.statusword(dr.state) for dr in self.drives]
        data[x2od.STATUSWORD] = np.array(words)

        def send(n, cob, payload):
            if n in f.dropped:
                return
            if n in f.late:
                late.append((cob, payload))
            else:
                self.network.send_message(cob, payload)

        for i, dr in enumerate(self.drives):
            for cob, entries, fmt in self._tpdo_formats.get(dr.node.id, []):
                payload = struct.pack(fmt, *(int(data[idx][i])
                                             for idx, _ in entries))
                send(dr.node.id, cob, payload)
        c = self.config
        tau = (np.zeros(4) if hanging
               else np.asarray(values["joint_torque_measured"], float))
        raw = u.encode_gauges(tau, np.full(4, c.gauges.initial_offset))
        for n, r in zip(c.gauges.node_ids, raw):
            send(n, 0x180 + n, struct.pack("<ii", int(r), 0))
        fz = (np.zeros(2) if hanging else
              np.array([values["grf_left"][1], values["grf_right"][1]]))
        raw = u.encode_grf(fz, np.full(2, c.grf.initial_offset))
        for n, r in zip(c.grf.node_ids, raw):
            send(n, 0x180 + n, struct.pack("<ii", int(r), 0))
        buttons = [0, 0, 0, 0]
        buttons[c.handle.dead_man_button] = int(dead_man
                                                and not f.dead_man_released)
        buttons[c.handle.e_stop_button] = int(f.e_stop_pressed)
        send(c.handle.node_id, 0x180 + c.handle.node_id, bytes(buttons))
        # the master polls right after its SYNC: wait for that poll a little
        if c.imu.enabled and self.imu_polled.wait(IMU_POLL_WAIT):
            self.imu_polled.clear()
            frame = u.encode_backpack(float(values["backpack_pitch"][0]),
                                      float(values["backpack_rate"][0]))
            reply = c.imu.network_id + IMU_REPLY_OFFSET
            for j in range(0, len(frame), 8):
                self.network.send_message(reply, frame[j:j + 8])
        return late

    def send_late(self, frames: list) -> None:
        for cob, payload in frames:
            self.network.send_message(cob, payload)

    def close(self) -> None:
        self.network.disconnect()
