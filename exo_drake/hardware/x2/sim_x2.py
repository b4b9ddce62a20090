"""``exo-drake sim-x2-can``: the simulated station behind the simulated X2
CAN network (:mod:`~exo_drake.hardware.x2.sim_nodes`).

The station (:func:`~exo_drake.station.make_station`, the physics of
``sim-hardware``) runs one control tick per SYNC, in the order of
:class:`~exo_drake.hardware.robot_loop.RobotLoop` so that one tick is the
lockstep's (docs/architecture.md, "One tick, the same as the direct
wiring"): on SYNC k the nodes send the readings the station's sensors hold
at t_k (and, last, the cycle marker), the station runs the updates and the
plant step of t_k; the target torques written after it (all four drives,
or whatever arrived before SYNC k+1) act from the plant step at
t_k + time_step, then the station advances to t_{k+1}.

The station's clock starts (t = 0) at the first SYNC at which all four
drives report "operation enabled"; before it the boards read the unloaded
exo hanging (gauges 0 Nm, no ground force), which is what the bridge's
zeroing expects. The scenario's gauges are not quantised by the station
(``sensors.torque_quantise`` false): the boards' counts are the
quantisation, with CORC's scale factors.

Faults (:class:`FaultSpec`, ``--fault KIND[:NODE]@START[+DURATION]``,
station time in s): ``heartbeat``, ``emcy``, ``drop``, ``late`` (a node),
``bus-off``, ``dead-man`` (released), ``e-stop`` (pressed).
"""

from __future__ import annotations

import dataclasses as dc
import math
import re
import time

import numpy as np
from pydrake.systems.analysis import Simulator

from exo_drake.hardware.x2 import od as x2od
from exo_drake.hardware.x2.canbus import cycle_marker
from exo_drake.hardware.x2.config import X2Config
from exo_drake.hardware.x2.sim_nodes import NodeFaults, SimX2Network
from exo_drake.config.params import ParamError
from exo_drake.ports import COMMAND_PORT, SENSOR_PORTS
from exo_drake.config.scenario import Scenario
from exo_drake.station import make_station

FAULT_KINDS = ("heartbeat", "emcy", "drop", "late", "bus-off", "dead-man",
               "e-stop")
_NODE_KINDS = ("heartbeat", "emcy", "drop", "late")
_SPEC = re.compile(r"^(?P<kind>[a-z-]+)(:(?P<node>\d+))?@(?P<start>[0-9.]+)"
                   r"(\+(?P<dur>[0-9.]+))?$")
LATCH_FRACTION = 0.02


@dc.dataclass(frozen=True)
class FaultSpec:
    kind: str
    node: int
    start: float
    duration: float = math.inf

    @staticmethod
    def parse(text: str, config: X2Config) -> "FaultSpec":
        """One ``--fault`` value, or ParamError naming it."""
        m = _SPEC.match(text.strip())
        if not m or m["kind"] not in FAULT_KINDS:
            raise ParamError(f"--fault: must be KIND[:NODE]@START[+DURATION] "
                             f"with KIND one of {', '.join(FAULT_KINDS)}, "
                             f"got {text!r}")
        kind = m["kind"]
        node = int(m["node"]) if m["node"] else 0
        names = config.node_names()
        if kind in _NODE_KINDS and node not in names:
            raise ParamError(f"--fault {text}: {kind} needs a node of the "
                             f"network ({sorted(names)}), got {node or 'none'}")
        if kind == "emcy" and node not in config.drives.node_ids:
            raise ParamError(f"--fault {text}: emcy needs a drive node "
                             f"({config.drives.node_ids})")
        dur = float(m["dur"]) if m["dur"] else math.inf
        return FaultSpec(kind, node, float(m["start"]), dur)

    def active(self, t: float) -> bool:
        return self.start - 1e-9 <= t < self.start + self.duration - 1e-9


def faults_at(specs, t: float) -> NodeFaults:
    f = NodeFaults()
    for s in specs:
        if not s.active(t):
            continue
        if s.kind == "heartbeat":
            f.heartbeat_stopped.add(s.node)
        elif s.kind == "emcy":
            f.emcy.add(s.node)
        elif s.kind == "drop":
            f.dropped.add(s.node)
        elif s.kind == "late":
            f.late.add(s.node)
        elif s.kind == "bus-off":
            f.bus_off = True
        elif s.kind == "dead-man":
            f.dead_man_released = True
        elif s.kind == "e-stop":
            f.e_stop_pressed = True
    return f


def prepare_scenario(scenario: Scenario) -> Scenario:
    """The scenario as the CAN station runs it (module doc): gauges not
    quantised by the station, vertical-only ground forces."""
    sensors = dc.replace(scenario.sensors, torque_quantise=False,
                         grf_mode="insole")
    return dc.replace(scenario, sensors=sensors)


@dc.dataclass
class SimRun:
    ticks: int
    overruns: int        # SYNCs that came while a tick was still running
    late_torques: int    # ticks whose torques were not all there in time
    log: dict


class SimX2Robot:
    """The station + the simulated network (module doc)."""

    def __init__(self, scenario: Scenario, config: X2Config, *, bus) -> None:
        self.scenario = prepare_scenario(scenario)
        self.station = make_station(self.scenario)
        self.params = self.station.params
        self.period = float(self.params.control_period)
        self.latch = LATCH_FRACTION * self.period
        if not self.latch < self.scenario.time_step:
            raise ParamError("time_step: must be longer than 2 % of the "
                             "control period")
        d = self.station.diagram
        self.simulator = Simulator(d)
        root = self.simulator.get_mutable_context()
        self.station.set_initial_state(root, 0.0)
        self._ctx = root
        self._torque = d.GetInputPort(COMMAND_PORT[0]).FixValue(
            root, np.zeros(4))
        self._sensors = {n: d.GetOutputPort(n) for n in SENSOR_PORTS}
        self.simulator.Initialize()
        self.net = SimX2Network(config, bus=bus)
        self.config = config

    def readings(self) -> dict:
        return {n: np.asarray(p.Eval(self._ctx), float)
                for n, p in self._sensors.items()}

    def run(self, *, duration: float, faults=(), idle_timeout: float = 60.0,
            on_ready=None) -> SimRun:
        """Answer SYNCs until ``duration`` s of station time (or no SYNC for
        ``idle_timeout`` s of wall time)."""
        net, h = self.net, self.period
        n_end = int(math.floor(duration / h + 1e-9))
        started, maps_loaded, k = False, False, 0
        overruns = late = 0
        rows: dict[str, list] = {"t": [], "applied_torque": [],
                                 "drive_state": [], "wall": []}
        if on_ready is not None:
            on_ready()
        while True:
            if started:
                # torques answering tick k-1, or SYNC k first (then late)
                while not (net.torques_in.is_set() or net.sync_event.is_set()):
                    net.wake.wait(idle_timeout)
                    net.wake.clear()
                if not net.torques_in.is_set():
                    late += 1
                tau = net.applied_torque()
                self._torque.GetMutableData().set_value(tau)
                rows["applied_torque"].append(tau)
                self.simulator.AdvanceTo(k * h)
            if not net.sync_event.wait(idle_timeout):
                break
            n = net.take_sync()
            overruns += max(0, n - 1)
            net.send_heartbeats(h)
            if not maps_loaded and net.operational():
                net.load_pdo_maps()
                maps_loaded = True
            t = k * h
            net.apply_faults(faults_at(faults, t) if started else NodeFaults(),
                             h)
            if not started and maps_loaded and net.all_enabled():
                started = True
            values = self.readings()
            held = net.send_cycle(values, hanging=not started, dead_man=True)
            net.network.send_message(x2od.TIME_COB, cycle_marker(k, h))
            net.send_late(held)
            if not started:
                continue
            rows["t"].append(t)
            rows["drive_state"].append(net.drive_states())
            rows["wall"].append(time.perf_counter())
            if k >= n_end:
                break
            self.simulator.AdvanceTo(t + 0.5 * self.latch)
            k += 1
        m = len(rows["applied_torque"])
        log = {"t": np.asarray(rows["t"][:m]),
               "applied_torque": np.asarray(rows["applied_torque"]).reshape(m, 4),
               "drive_state": np.asarray(rows["drive_state"][:m]).reshape(m, 4),
               "wall": np.asarray(rows["wall"][:m])}
        return SimRun(len(rows["t"]), overruns, late, log)

    def close(self) -> None:
        self.net.close()
