"""``exo-drake x2-bridge``: the X2's CAN bus <-> ``exo_status`` /
``exo_command``, with the robot side's safety.

One SYNC cycle: SYNC and IMU poll, the cycle's process data, the network
monitor's :class:`~exo_drake.hardware.x2.monitor.X2Fault` bits, ``exo_status``
signed and published, a valid answering ``exo_command`` awaited (a forged
answer does not end the wait) and the newest valid command taken by the
project's :class:`~exo_drake.hardware.robot_safety.RobotCommandGate` (key,
sessions, sequence and every robot-side check), the enable ramp x the
gate's torque (0 on a blocking fault) written (RPDO4), ``x2_robot_status``
published. Paced in real time or by the simulated robot's cycle marker.
The cycle in full: docs/architecture.md, "The X2 on its CAN bus".
"""

from __future__ import annotations

import collections
import dataclasses as dc
import enum
import math
import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from exo_drake.hardware.auth import MessageAuth
from exo_drake.hardware.lcmtypes import x2_robot_status
from exo_drake.hardware.link import CommandInbox, answers_status
from exo_drake.hardware.robot_safety import RobotCommandGate
from exo_drake.hardware.robot_status import RobotStatusEncoder
from exo_drake.hardware.x2 import cia402
from exo_drake.hardware.x2.config import X2Config
from exo_drake.hardware.x2.master import StartupError, X2Master
from exo_drake.hardware.x2.monitor import (BLOCKING, EnableRamp,
                                           NetworkMonitor, X2Fault)
from exo_drake.config.params import ExoParams
from exo_drake.ports import SENSOR_PORTS, X2_ROBOT_CHANNEL

ROBOT_CHANNEL = X2_ROBOT_CHANNEL
ENABLE_TIMEOUT = 1.0      # s of cycles for the drives to reach each state
LATCH_FRACTION = 0.02


class Phase(enum.IntEnum):
    STARTING = 0
    RUNNING = 1
    STOPPING = 2


def make_bridge_diagram(params: ExoParams, *, auth: MessageAuth | None,
                        timeout: float | None = None,
                        robot_limits: bool = True):
    """RobotStatusEncoder (vertical-only GRF, the gate's session) +
    RobotCommandGate (``auth``: the deployment's key, ``None`` never
    enables; docs/security.md), the gate's joint inputs fed by the same
    measured joint state. Exported inputs: the SENSOR_PORTS,
    ``status_dead_man``, ``dead_man`` (the gate's), ``e_stop``,
    ``lcm_command`` (a CommandInbox); outputs ``lcm_status``,
    ``motor_torque``, ``fault``, ``enabled``, ``shut_down``."""
    b = DiagramBuilder()
    period = params.control_period
    gate = RobotCommandGate(
        params, auth=auth, timeout=timeout,
        latch_offset=LATCH_FRACTION * period, limits=robot_limits)
    enc = b.AddNamedSystem("status_encoder", RobotStatusEncoder(
        params, has_horizontal_grf=False, session=gate.robot_session))
    b.AddNamedSystem("command_gate", gate)
    for name in SENSOR_PORTS:
        b.ExportInput(enc.GetInputPort(name), name)
    for name in ("joint_position", "joint_velocity"):
        b.ConnectInput(name, gate.GetInputPort(name))
    b.ExportInput(enc.GetInputPort("dead_man"), "status_dead_man")
    for name in ("dead_man", "e_stop", "lcm_command"):
        b.ExportInput(gate.GetInputPort(name), name)
    b.Connect(gate.GetOutputPort("shut_down"), enc.GetInputPort("shut_down"))
    b.ExportOutput(enc.GetOutputPort("lcm_status"), "lcm_status")
    for name in ("motor_torque", "fault", "enabled", "shut_down"):
        b.ExportOutput(gate.GetOutputPort(name), name)
    d = b.Build()
    d.set_name("x2_bridge")
    return d, gate


@dc.dataclass
class BridgeStats:
    cycles: int = 0
    statuses: int = 0
    answered: int = 0           # commands answering their status in time
    latency: list = dc.field(default_factory=list)    # s, SYNC -> written
    cpu: list = dc.field(default_factory=list)        # s of CPU per cycle
    fault_cycles: dict = dc.field(default_factory=dict)
    faults_named: list = dc.field(default_factory=list)
    interrupted: bool = False


class X2Bridge:
    """The bridge (module doc). ``lcm``: the project's LCM bus
    (:func:`~exo_drake.hardware.bus.open_bus`); ``auth``: the deployment's
    key (``MessageAuth.insecure()`` for none; ``None``: never enabled)."""

    def __init__(self, config: X2Config, params: ExoParams, *, lcm,
                 auth: MessageAuth | None,
                 master: X2Master | None = None,
                 status_channel: str, command_channel: str,
                 robot_channel: str = ROBOT_CHANNEL, paced: bool = False,
                 paced_timeout: float = 5.0, command_wait: float | None = None,
                 zero_gauges: bool = False, timeout: float | None = None,
                 robot_limits: bool = True) -> None:
        self.config, self.params = config, params
        self.h = float(params.control_period)
        s = config.safety
        self.paced = paced
        self.pdo_wait = paced_timeout if paced else s.pdo_deadline_fraction * self.h
        self.command_wait = (command_wait if command_wait is not None else
                             (1.0 if paced else s.command_wait_fraction * self.h))
        self.master = master if master is not None else X2Master(
            config, period=self.h)
        self.lcm = lcm
        self.status_channel, self.robot_channel = status_channel, robot_channel
        self._inbox: collections.deque = collections.deque()
        lcm.Subscribe(command_channel, self._inbox.append)
        self._received: list[bytes] = []   # since the last latch
        self._answer_of: int | None = None  # the status a valid answer named
        self._batch = 0
        self._auth = auth
        self._signer = auth or MessageAuth.insecure()
        self.diagram, self.gate = make_bridge_diagram(
            params, auth=auth, timeout=timeout, robot_limits=robot_limits)
        self.sim = Simulator(self.diagram)
        ctx = self.sim.get_mutable_context()
        self.ctx = ctx
        d = self.diagram
        self._fixed = {n: d.GetInputPort(n).FixValue(ctx, np.zeros(k))
                       for n, k in SENSOR_PORTS.items()}
        for n in ("status_dead_man", "dead_man", "e_stop"):
            self._fixed[n] = d.GetInputPort(n).FixValue(ctx, [0.0])
        self._command = d.GetInputPort("lcm_command").FixValue(
            ctx, AbstractValue.Make(CommandInbox()))
        self._out = {n: d.GetOutputPort(n) for n in
                     ("lcm_status", "motor_torque", "fault", "enabled")}
        self.sim.Initialize()
        m = self.master
        self.monitor = NetworkMonitor(
            expected=m.expected, heartbeat_ms=m.heartbeat_ms, names=m.names,
            period=self.h, pdo_timeout_periods=s.pdo_timeout_periods,
            heartbeat_timeout_factor=s.heartbeat_timeout_factor)
        self.ramp = EnableRamp(ramp_in=s.ramp_in, ramp_out=s.ramp_out,
                               period=self.h)
        self.zero_gauges = zero_gauges
        self.stats = BridgeStats()
        self._last_named = (0, 0)

    # -- helpers ------------------------------------------------------------
    def _set(self, name: str, value) -> None:
        self._fixed[name].GetMutableData().set_value(
            np.asarray(value, float).reshape(-1))

    def _pump(self, timeout_ms: int, seq: int) -> None:
        self.lcm.HandleSubscriptions(int(timeout_ms))
        while self._inbox:
            data = bytes(self._inbox.popleft())
            self._received.append(data)
            if answers_status(data, seq, auth=self._auth,
                              robot_session=self.gate.robot_session):
                self._answer_of = seq

    def _answered(self, seq: int) -> bool:
        return self._answer_of == seq

    def _wait_command(self, seq: int) -> bool:
        deadline = time.perf_counter() + self.command_wait
        self._pump(0, seq)
        while not self._answered(seq):
            left = deadline - time.perf_counter()
            if left <= 0:
                return False
            self._pump(max(1, int(math.ceil(left * 1e3))), seq)
        return True

    def _publish_robot(self, *, k, t, seq, phase, v, gate_fault, gate_tau,
                       written, units, latency, cpu) -> None:
        r = x2_robot_status()
        r.utime = int(round(t * 1e6))
        r.sync_count = k
        r.status_sequence = seq
        r.phase = int(phase)
        r.gate_fault = int(gate_fault)
        r.bridge_fault = int(self.monitor.fault) | (
            int(X2Fault.RAMPING) if 0.0 < self.ramp.gain < 1.0 else 0)
        r.fault_node = int(self.monitor.node)
        r.fault_text = self.monitor.text
        r.dead_man, r.e_stop = bool(v["dead_man"]), bool(v["e_stop"])
        r.ramp = float(self.ramp.gain)
        r.num_joints = 4
        r.gate_torque = [float(x) for x in gate_tau]
        r.torque_written = [float(x) for x in written]
        r.target_torque = [int(x) for x in units]
        r.torque_actual = [float(x) for x in v["torque_actual"]]
        r.statusword = [int(x) for x in v["statusword"]]
        r.drive_state = [int(cia402.drive_state(int(w)))
                         for w in v["statusword"]]
        r.latency_us = int(round(latency * 1e6))
        r.cpu_us = int(round(cpu * 1e6))
        self.lcm.Publish(self.robot_channel, r.encode())

    # -- the run ------------------------------------------------------------
    def run(self, *, duration: float, on_status=None) -> BridgeStats:
        """Start the network, run until ``duration`` s of status time after
        the drives are enabled (or Ctrl-C), bring the drives back out.
        Raises StartupError (one line) when a node is missing or refuses."""
        m, h = self.master, self.h
        m.start()
        self.monitor.start_heartbeats(0.0)
        n_end = int(math.floor(duration / h + 1e-9))
        phase, stage, stage_k = Phase.STARTING, "pdos", 0
        zero_raw: list = []
        seq = -1
        reenable = None
        last_raw_dead_man = False
        k = 0
        t_wall0 = time.perf_counter()
        try:
            while True:
                cpu0 = time.process_time()
                t = k * h if self.paced else time.perf_counter() - t_wall0
                t_sync = m.begin(k, t, paced=self.paced)
                cyc = m.collect(self.pdo_wait, paced=self.paced)
                v = m.values()
                states = [cia402.drive_state(int(w)) for w in v["statusword"]]
                enabled = {n: s == cia402.DriveState.OPERATION_ENABLED
                           for n, s in zip(self.config.drives.node_ids, states)}
                watch = phase == Phase.RUNNING and reenable is None
                self.monitor.update(cyc, drives_enabled=enabled if watch else None)
                gate_fault, gate_tau = 0, np.zeros(4)
                written, units, latency = np.zeros(4), np.zeros(4, int), 0.0
                raw_dm = v["dead_man"]
                if phase == Phase.STARTING:
                    stage, stage_k, zero_raw = self._startup(
                        stage, stage_k, cyc, v, states, zero_raw, k)
                    if stage == "running":
                        phase = Phase.RUNNING
                if phase == Phase.RUNNING:
                    seq += 1
                    if (self.monitor.latched and raw_dm and not last_raw_dead_man):
                        cleared = self.monitor.drive_cleared
                        ok = (not self.monitor.latched & X2Fault.EMCY
                              or self.monitor.latched_node in cleared)
                        if self.monitor.acknowledge(ok):
                            reenable = (0, k)
                    if reenable is not None:
                        reenable = self._reenable(reenable, states, k)
                    gate_fault, gate_tau, written, units = self._tick(seq, v, reenable)
                    latency = time.perf_counter() - t_sync
                    self.stats.statuses += 1
                    if on_status is not None:
                        on_status(seq)
                last_raw_dead_man = raw_dm
                cpu = time.process_time() - cpu0
                self._publish_robot(k=k, t=t, seq=seq if phase == Phase.RUNNING
                                    else -1, phase=phase, v=v,
                                    gate_fault=gate_fault, gate_tau=gate_tau,
                                    written=written, units=units,
                                    latency=latency, cpu=cpu)
                self._count(phase, latency, cpu)
                k += 1
                if phase == Phase.RUNNING and seq >= n_end:
                    break
                self._pace(t_sync, t_wall0, k)
        except KeyboardInterrupt:
            self.stats.interrupted = True
        finally:
            self._stop(k)
        return self.stats

    def _count(self, phase, latency, cpu) -> None:
        st = self.stats
        st.cycles += 1
        if phase == Phase.RUNNING:
            st.latency.append(latency)
            st.cpu.append(cpu)
        f = int(self.monitor.fault)
        for bit in X2Fault:
            if bit and f & bit:
                st.fault_cycles[bit.name] = st.fault_cycles.get(bit.name, 0) + 1
        key = (f & ~int(X2Fault.PDO_LATE), self.monitor.node)
        if self.monitor.text and key[0] and key != self._last_named:
            if len(st.faults_named) < 1000:
                st.faults_named.append(self.monitor.text)
        self._last_named = key

    def _pace(self, t_sync: float, t_wall0: float, k: int) -> None:
        due = (t_sync + self.h) if self.paced else (t_wall0 + k * self.h)
        while True:
            left = due - time.perf_counter()
            if left <= 0:
                return
            time.sleep(min(left, 0.0005) if left < 0.002 else left - 0.001)

    def _startup(self, stage, stage_k, cyc, v, states, zero_raw, k):
        """The start-up stages: all process data there, zeroing (optional),
        the drives enabled (module doc of master)."""
        m = self.master
        n_enable = max(2, int(round(ENABLE_TIMEOUT / self.h)))
        complete = all(key in cyc.on_time for key in m.expected)
        if stage == "pdos":
            if complete:
                return ("zero" if self.zero_gauges else "enable"), k, []
            if k > n_enable:
                missing = sorted({m.names.get(n, n) for key, n in
                                  m.expected.items() if key not in cyc.on_time},
                                 key=str)
                raise StartupError(f"no process data from {', '.join(map(str, missing))} "
                                   f"after {k} SYNCs")
            return stage, stage_k, zero_raw
        if stage == "zero":
            zero_raw.append(np.concatenate([v["raw_gauges"], v["raw_grf"]]))
            if len(zero_raw) * self.h >= self.config.gauges.calibration_time:
                raw = np.asarray(zero_raw)
                m.gauge_offset = raw[:, :4].mean(axis=0)
                m.grf_offset = raw[:, 4:].mean(axis=0)
                flat = [i for i in range(raw.shape[1])
                        if np.all(raw[:, i] == raw[0, i])]
                self.zero_report = (m.gauge_offset.copy(), m.grf_offset.copy(),
                                    flat)
                return "enable", k, []
            return stage, stage_k, zero_raw
        if stage == "enable":
            m.set_controlword([cia402.FAULT_RESET] * 4)
            return "shutdown", k, []
        if stage == "shutdown":
            m.set_controlword([cia402.SHUTDOWN] * 4)
            if all(s in (cia402.DriveState.READY_TO_SWITCH_ON,
                         cia402.DriveState.SWITCHED_ON) for s in states):
                m.set_controlword([cia402.ENABLE_OPERATION] * 4)
                return "operate", k, []
        if stage == "operate" and all(
                s == cia402.DriveState.OPERATION_ENABLED for s in states):
            return "running", k, []
        if k - stage_k > n_enable:
            bad = [f"node {n} ({m.names[n]}) {s.name}" for n, s in
                   zip(self.config.drives.node_ids, states)
                   if s != cia402.DriveState.OPERATION_ENABLED]
            raise StartupError("drives not enabled after "
                               f"{ENABLE_TIMEOUT:g} s: {', '.join(bad)}")
        return stage, stage_k, zero_raw

    def _reenable(self, reenable, states, k):
        """After an acknowledged drive fault: fault reset, shutdown, enable
        operation, one cycle each at least; None when enabled again."""
        step, since = reenable
        m = self.master
        if step == 0:
            m.set_controlword([cia402.FAULT_RESET] * 4)
            return (1, k)
        if step == 1:
            m.set_controlword([cia402.SHUTDOWN] * 4)
            if all(s in (cia402.DriveState.READY_TO_SWITCH_ON,
                         cia402.DriveState.SWITCHED_ON) for s in states):
                m.set_controlword([cia402.ENABLE_OPERATION] * 4)
                return (2, k)
        if step == 2 and all(s == cia402.DriveState.OPERATION_ENABLED
                             for s in states):
            return None
        if k - since > ENABLE_TIMEOUT / self.h:
            return None       # watched again: DRIVE_FAULT latches again
        return (step, since)

    def _tick(self, seq: int, v: dict, reenable):
        """Status ``seq`` out, its command through the gate and the ramp,
        the torques written (module doc)."""
        h = self.h
        t_k = seq * h
        blocking = bool(self.monitor.fault & BLOCKING) or reenable is not None
        raw = bool(v["dead_man"])
        eff = self.ramp.effective_dead_man(raw)
        for name in SENSOR_PORTS:
            self._set(name, v[name])
        self._set("status_dead_man", [float(eff and not blocking)])
        self._set("dead_man", [float(eff)])
        self._set("e_stop", [float(v["e_stop"])])
        self.sim.AdvanceTo(t_k)
        status = self._out["lcm_status"].Eval(self.ctx)
        self.lcm.Publish(self.status_channel, self._signer.sign_message(status))
        if self._wait_command(seq):
            self.stats.answered += 1
        # every command received since the last latch: the gate takes the
        # newest valid one (robot_safety.py)
        self._batch += 1
        self._command.GetMutableData().set_value(
            CommandInbox(self._batch, tuple(self._received)))
        self._received = []
        self.sim.AdvanceTo(t_k + 2 * LATCH_FRACTION * h)
        gate_tau = np.asarray(self._out["motor_torque"].Eval(self.ctx), float)
        gate_fault = int(self._out["fault"].Eval(self.ctx)[0])
        gate_ok = bool(self._out["enabled"].Eval(self.ctx)[0])
        r = self.ramp.step(pressed=raw, blocked=blocking or not gate_ok)
        tau = r * gate_tau if not blocking else np.zeros(4)
        units = self.master.write(tau)
        written = self.master.units.decode_torque(units)
        return gate_fault, gate_tau, written, units

    def _stop(self, k: int) -> None:
        """Zero torque, the drives back out (0x06, then 0x00), NMT
        pre-operational."""
        m = self.master
        try:
            m.write(np.zeros(4))
            for word in (cia402.SHUTDOWN, cia402.DISABLE_VOLTAGE):
                m.set_controlword([word] * 4)
                m.begin(k, k * self.h, paced=self.paced)
                m.collect(min(self.pdo_wait, 0.2), paced=self.paced)
                k += 1
        finally:
            m.shutdown()
