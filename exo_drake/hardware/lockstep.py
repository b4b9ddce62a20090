"""The simulated exo and the hardware controller in ONE process, in lockstep.

The two Diagrams that run as two processes on a real LCM bus --
``exo-drake sim-hardware`` (:func:`~exo_drake.hardware.sim_robot.
make_sim_robot_diagram`) and ``exo-drake hardware`` (:func:`~exo_drake.
hardware.interface.make_hardware_diagram` around the unchanged controller
Diagram) -- share one ``DrakeLcm("memq://")`` here, each in its own
``Simulator``, advanced alternately one control tick at a time. Nothing
but LCM connects them: every status and every command is encoded,
dispatched by ``DrakeLcm.HandleSubscriptions`` (which the
``LcmInterfaceSystem`` of each Diagram calls on every Simulator step) and
decoded.

How a tick runs (h = control period, delta = 1 % of h, the command
publisher's offset, :data:`~exo_drake.hardware.interface.
PUBLISH_OFFSET_FRACTION`)::

    robot.Initialize()            publishes status 0 (initial sensor sample) at t = 0
    lcm.HandleSubscriptions(0)    dispatches it to the controller's subscriber, which
    controller.Initialize()       takes it at initialization (LcmSubscriberSystem
                                  processes a received message in its init event)
    for k = 0, 1, ...:
      controller.AdvanceTo(t_k + delta)  the LcmInterfaceSystem pumps status k into the
                                  subscriber before t_k; the StatusDecoder takes it at
                                  t_k (unrestricted update), the controller's discrete
                                  updates at t_k compute command k from it, the
                                  publisher sends command k at t_k + delta
      robot.AdvanceTo(t_{k+1})    command k pumped at once, latched by the RobotCommandGate
                                  at t_k + 2 % h, applied from the plant step at
                                  t_k + time_step; status k+1 sent at t_{k+1}

This is the timing of the directly wired simulation
(:func:`exo_drake.simulation.build_simulation`) exactly: there the
controller's discrete update at t_k reads the station's sensor holds
(sample t_{k-1}) and the plant sees the new command from its step at
t_k + time_step on (its step at t_k reads the previous command, the update
at t_k being simultaneous). Here status k carries the same holds, command k
is computed from the same numbers (LCM encodes IEEE doubles exactly) and
reaches the same plant step. So the two wirings give the same run **bit
for bit** -- no latency difference (tests/test_hardware_lockstep.py
checks torques, states and interaction metrics to 1e-9). The controller's
direct-feedthrough outputs are logged with a
:class:`~exo_drake.hardware.tick_sampler.TickSampler`, which sees them as
the controller's own updates do.

Real time. This loop is not paced (``realtime=True`` sleeps until each
tick's wall time). On a real bus the two sides run as two processes, each
``Simulator`` with ``set_target_realtime_rate(1.0)``, advanced tick by tick
(:func:`run_realtime`): the controller's decoder takes, at each of its
ticks, the newest status received; the robot's gate latches, at each of
its ticks, the newest command. Their clocks are not aligned, so the loop
latency becomes one to two control periods instead of the one above
(statuses and commands each wait up to a period for the other side's next
tick), plus the bus delay and the scheduling jitter measured by ``--timing``.
"""

from __future__ import annotations

import dataclasses as dc
import json
import math
import time
from pathlib import Path
from typing import Callable

import numpy as np
from pydrake.lcm import DrakeLcm, DrakeLcmInterface
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from exo_drake.hardware.encoder import ControllerMode
from exo_drake.hardware.interface import (COMMAND_CHANNEL,
                                          PUBLISH_OFFSET_FRACTION,
                                          STATUS_CHANNEL,
                                          make_hardware_diagram)
from exo_drake.hardware.lcm_log import LcmLogRecorder
from exo_drake.hardware.sim_robot import SimRobot, make_sim_robot_diagram
from exo_drake.hardware.tick_sampler import TickSampler
from exo_drake.params import ExoParams
from exo_drake.ports import COMMAND_PORT, DIAGNOSTIC_PORTS, SENSOR_PORTS
from exo_drake.station import Scenario, scenario_to_yaml

# What the controller side logs each tick: controller outputs and the
# decoder's outputs (the readings the controller used, its status faults).
CONTROLLER_SIGNALS = {COMMAND_PORT[0]: COMMAND_PORT[1], **DIAGNOSTIC_PORTS}
DECODER_SIGNALS = {**SENSOR_PORTS, "status_fault": 1, "valid": 1,
                   "status_sequence": 1, "enable": 1}
# Extra robot-side signals logged besides simulation.STATION_LOGS.
BRIDGE_LOGS = ("bridge_motor_torque", "bridge_fault")
LCM_LOG_NAME = "exo.lcmlog"


def make_observer(controller: Diagram) -> Diagram:
    """``controller`` with its ``motor_torque`` replaced by zeros (the
    ``controller: none`` / no-drive conditions: the WECC Diagram only
    observes, as in :func:`exo_drake.simulation.build_simulation`)."""
    b = DiagramBuilder()
    c = b.AddNamedSystem("observed", controller)
    for i in range(c.num_input_ports()):
        port = c.get_input_port(i)
        b.ExportInput(port, port.get_name())
    zero = b.AddNamedSystem("zero_command",
                            ConstantVectorSource(np.zeros(COMMAND_PORT[1])))
    b.ExportOutput(zero.get_output_port(), COMMAND_PORT[0])
    for i in range(c.num_output_ports()):
        port = c.get_output_port(i)
        if port.get_name() != COMMAND_PORT[0]:
            b.ExportOutput(port, port.get_name())
    d = b.Build()
    d.set_name(f"{controller.get_name()}_observer")
    return d


def scenario_controller(scenario: Scenario, params: ExoParams) -> Diagram:
    """The controller Diagram of ``scenario`` as it runs over LCM: the same
    as the direct simulation's (:func:`exo_drake.simulation.make_controller`),
    commanding zero torque for ``controller: none`` or ``drive: no-drive``."""
    from exo_drake.simulation import make_controller

    ctrl = make_controller(scenario, params)
    if scenario.controller == "none" or scenario.drive == "no-drive":
        ctrl = make_observer(ctrl)
    return ctrl


def subject_params(scenario: Scenario, params: ExoParams | None = None
                   ) -> ExoParams:
    """The exo parameters fitted to the scenario's subject, exactly as
    :func:`~exo_drake.station.make_station` fits them (``station.params``:
    link lengths, ankle height, heel and toe) -- what the controller of a
    hardware run or a replay must be given."""
    from exo_drake.params import load_params
    from exo_drake.station.anthropometry import make_anthropometry
    from exo_drake.station.station import fit_params

    if params is None:
        params = load_params(scenario.params_file or None)
    sub = scenario.subject
    return fit_params(params, make_anthropometry(
        sub.body_mass, sub.height, thigh_length=sub.thigh_length,
        shank_length=sub.shank_length))


def controller_mode_of(mode: str) -> ControllerMode:
    return ControllerMode.HAPTIC if mode == "haptic" else ControllerMode.TRANSPARENT


@dc.dataclass
class ControllerSide:
    """The hardware controller Diagram + a TickSampler of its signals."""

    diagram: Diagram
    hardware: Diagram
    sampler: TickSampler

    def read_tick(self, root_context) -> dict[str, np.ndarray]:
        """The sampled signals of the last tick (after ``AdvanceTo`` past it)."""
        ctx = self.sampler.GetMyContextFromRoot(root_context)
        return {name: self.sampler.GetOutputPort(name).Eval(ctx).copy()
                for name in {**CONTROLLER_SIGNALS, **DECODER_SIGNALS}}


def make_controller_side(params: ExoParams, *, controller: Diagram,
                         lcm: DrakeLcmInterface,
                         status_channel: str = STATUS_CHANNEL,
                         command_channel: str = COMMAND_CHANNEL,
                         timeout: float | None = None,
                         controller_mode: ControllerMode
                         = ControllerMode.TRANSPARENT) -> ControllerSide:
    """``make_hardware_diagram(params, controller=..., lcm=...)`` plus a
    :class:`TickSampler` of ``CONTROLLER_SIGNALS`` and ``DECODER_SIGNALS``."""
    b = DiagramBuilder()
    hw = b.AddNamedSystem("exo_hardware", make_hardware_diagram(
        params, controller=controller, lcm=lcm, status_channel=status_channel,
        command_channel=command_channel, timeout=timeout,
        controller_mode=controller_mode))
    sizes = {**CONTROLLER_SIGNALS, **DECODER_SIGNALS}
    sampler = b.AddNamedSystem("tick_sampler", TickSampler(
        sizes, period=params.control_period))
    for name in sizes:
        b.Connect(hw.GetOutputPort(name), sampler.GetInputPort(name))
    d = b.Build()
    d.set_name("controller_side")
    return ControllerSide(d, hw, sampler)


@dc.dataclass
class TickTiming:
    """Wall-clock statistics of a tick loop (microseconds)."""

    ticks: int
    period_us: float
    wall_median_us: float        # wall time per tick (unpaced: compute)
    wall_p99_us: float
    wall_max_us: float
    lateness_median_us: float    # tick time - its scheduled wall time
    lateness_p99_us: float       # (paced loops only, else NaN)
    lateness_max_us: float
    overruns: int                # paced: ticks later than one period;
                                 # unpaced: ticks slower than real time

    @staticmethod
    def from_samples(wall_s, lateness_s, period: float) -> "TickTiming":
        c = np.asarray(wall_s, float) * 1e6
        lt = np.asarray(lateness_s, float) * 1e6
        nan = float("nan")

        def q(x, p):
            return float(np.percentile(x, p)) if x.size else nan
        return TickTiming(
            ticks=int(c.size), period_us=period * 1e6,
            wall_median_us=q(c, 50), wall_p99_us=q(c, 99),
            wall_max_us=float(c.max()) if c.size else nan,
            lateness_median_us=q(lt, 50), lateness_p99_us=q(lt, 99),
            lateness_max_us=float(lt.max()) if lt.size else nan,
            overruns=int(np.count_nonzero(
                (lt if lt.size else c) > period * 1e6)))

    def as_dict(self) -> dict:
        return {k: (None if isinstance(v, float) and not math.isfinite(v)
                    else v) for k, v in dc.asdict(self).items()}

    def summary(self) -> str:
        s = (f"{self.ticks} ticks of {self.period_us:.0f} us: wall per tick "
             f"median {self.wall_median_us:.0f} us, p99 "
             f"{self.wall_p99_us:.0f} us, max {self.wall_max_us:.0f} us")
        if math.isfinite(self.lateness_median_us):
            s += (f"; lateness median {self.lateness_median_us:.0f} us, p99 "
                  f"{self.lateness_p99_us:.0f} us, max "
                  f"{self.lateness_max_us:.0f} us")
        s += f"; {self.overruns} overruns"
        return s


class Lockstep:
    """Simulated exo + hardware controller over one in-process LCM bus.

    ``controller``: the controller Diagram (default
    :func:`scenario_controller`, built with ``robot.params``, the
    subject-fitted parameters). ``record``: path of an LCM event log of
    both channels (:class:`~exo_drake.hardware.lcm_log.LcmLogRecorder`).
    """

    def __init__(self, scenario: Scenario, params: ExoParams | None = None, *,
                 lcm: DrakeLcmInterface | None = None,
                 controller: Diagram | Callable[[ExoParams], Diagram] | None
                 = None,
                 status_channel: str = STATUS_CHANNEL,
                 command_channel: str = COMMAND_CHANNEL,
                 timeout: float | None = None,
                 robot_timeout: float | None = None,
                 record: str | Path | None = None) -> None:
        self.scenario = scenario
        self.lcm = lcm if lcm is not None else DrakeLcm("memq://")
        self.recorder = (LcmLogRecorder(self.lcm, record,
                                        (status_channel, command_channel))
                         if record is not None else None)
        rb = DiagramBuilder()
        self.robot: SimRobot = make_sim_robot_diagram(
            scenario, params, lcm=self.lcm, status_channel=status_channel,
            command_channel=command_channel, timeout=robot_timeout,
            builder=rb)
        p = self.params = self.robot.params
        self.period = p.control_period
        from exo_drake.simulation import STATION_LOGS
        rd = self.robot.diagram
        self.robot_sinks = {
            key: LogVectorOutput(rd.GetOutputPort(port), rb, self.period)
            for key, port in {**STATION_LOGS,
                              **{k: k for k in BRIDGE_LOGS}}.items()}
        self.robot_root = rb.Build()
        self.robot_root.set_name("sim_robot_logged")
        if controller is None:
            controller = scenario_controller(scenario, p)
        elif not isinstance(controller, Diagram):
            controller = controller(p)
        self.controller = controller
        self.side = make_controller_side(
            p, controller=controller, lcm=self.lcm,
            status_channel=status_channel, command_channel=command_channel,
            timeout=timeout, controller_mode=controller_mode_of(scenario.mode))
        self.robot_sim = Simulator(self.robot_root)
        self.robot.set_initial_state(self.robot_sim.get_mutable_context(), 0.0)
        self.controller_sim = Simulator(self.side.diagram)
        self.k = 0                 # next controller tick
        self.rows: list[dict] = []  # controller-side samples, tick 0..k-1
        self.compute_s: list[float] = []
        self.lateness_s: list[float] = []
        self._initialized = False
        self._delta = PUBLISH_OFFSET_FRACTION * self.period

    # -- driving -----------------------------------------------------------
    def initialize(self) -> None:
        if self._initialized:
            return
        self.robot_sim.Initialize()       # status 0 published at t = 0
        # Dispatch it now: the controller's LcmSubscriberSystem takes a
        # message already received when it is initialized (its
        # LcmInterfaceSystem would pump the bus only after that).
        self.lcm.HandleSubscriptions(0)
        self.controller_sim.Initialize()  # its subscriber takes status 0
        self._initialized = True

    def set_dead_man(self, pressed: bool) -> None:
        """Press (True) or release (False) the robot's dead-man switch."""
        rd = self.robot.diagram
        ctx = rd.GetMyMutableContextFromRoot(self.robot_sim.get_mutable_context())
        rd.GetInputPort("dead_man").FixValue(ctx, [1.0 if pressed else 0.0])

    def step(self, *, controller: bool = True) -> None:
        """One tick: controller tick k (unless ``controller=False``: the
        controller is frozen, no command is sent), then the robot to
        t_{k+1}. A frozen controller catches up at its next tick."""
        self.initialize()
        k = self.k
        if controller:
            self.controller_sim.AdvanceTo(k * self.period + self._delta)
            self.rows.append(self.side.read_tick(
                self.controller_sim.get_context()))
        else:
            self.rows.append(None)
        self.robot_sim.AdvanceTo((k + 1) * self.period)
        self.k = k + 1

    def finish(self) -> None:
        """The controller's tick for the robot's last status (so both
        sides have a sample at the final time)."""
        self.initialize()
        self.controller_sim.AdvanceTo(self.k * self.period + self._delta)
        self.rows.append(self.side.read_tick(self.controller_sim.get_context()))
        if self.recorder is not None:
            self.lcm.HandleSubscriptions(0)  # flush the last messages

    def run(self, duration: float, *, realtime: bool = False,
            progress: Callable[[float], None] | None = None) -> None:
        """Run ticks until ``duration`` (then :meth:`finish`); records the
        per-tick wall time (and, ``realtime``, the lateness of each tick
        against its wall-clock schedule, sleeping when ahead)."""
        self.initialize()
        n = int(math.floor(duration / self.period + 1e-9))
        wall0 = time.perf_counter() - self.k * self.period
        for _ in range(self.k, n):
            if realtime:
                target = wall0 + self.k * self.period
                now = time.perf_counter()
                if now < target:
                    time.sleep(target - now)
                self.lateness_s.append(time.perf_counter() - target)
            t0 = time.perf_counter()
            self.step()
            self.compute_s.append(time.perf_counter() - t0)
            if progress is not None and self.k % 50 == 0:
                progress(self.k * self.period)
        self.finish()

    def timing(self) -> TickTiming:
        return TickTiming.from_samples(self.compute_s, self.lateness_s,
                                       self.period)

    def close(self) -> None:
        if self.recorder is not None:
            self.recorder.close()

    # -- logs --------------------------------------------------------------
    def robot_log(self, key: str) -> np.ndarray:
        """Rows (one per tick t_0..t_k) of a robot-side logged signal."""
        return self.robot_sinks[key].FindLog(
            self.robot_sim.get_context()).data().T.copy()

    def collect_log(self) -> dict[str, np.ndarray]:
        """The run as the :mod:`~exo_drake.analysis.log_schema` dict, the
        same keys as the direct simulation's ``log.npz`` (plus
        ``bridge_motor_torque``, ``bridge_fault``, ``status_fault``,
        ``status_sequence``: the robot side's applied torque and faults,
        the controller side's status faults). Ticks at which the
        controller was frozen are dropped."""
        from exo_drake.simulation import (CONTROLLER_LOGS, STATION_LOGS,
                                          assemble_log)
        ctx = self.robot_sim.get_context()
        sink = self.robot_sinks["grf_left"].FindLog(ctx)
        t = sink.sample_times().copy()
        n = min(len(t), len(self.rows))
        keep = [i for i in range(n) if self.rows[i] is not None]
        raw = {key: self.robot_log(key)[keep] for key in STATION_LOGS}
        for key, port in CONTROLLER_LOGS.items():
            raw[key] = np.array([self.rows[i][port] for i in keep])
        log = assemble_log(raw, t[keep], self.scenario)
        for key in BRIDGE_LOGS:
            log[key] = self.robot_log(key)[keep]
        log["bridge_fault"] = log["bridge_fault"][:, 0]
        for key in ("status_fault", "status_sequence"):
            log[key] = np.array([self.rows[i][key][0] for i in keep])
        return log


@dc.dataclass
class LockstepResult:
    scenario: Scenario
    metrics: dict
    log: dict
    timing: TickTiming
    realtime_factor: float
    wall_time: float
    interrupted: bool
    out_dir: Path | None
    lcm_log: Path | None


def run_lockstep(scenario: Scenario, *, out_dir: str | Path | None = None,
                 params: ExoParams | None = None, realtime: bool = False,
                 record_lcm: bool = True,
                 status_channel: str = STATUS_CHANNEL,
                 command_channel: str = COMMAND_CHANNEL,
                 progress: bool = False) -> LockstepResult:
    """``exo-drake sim-hardware --lockstep``: run ``scenario`` with the
    simulated exo and the hardware controller over memq:// LCM; write the
    run folder of ``exo-drake simulate`` (scenario.yaml, log.npz,
    metrics.json) plus ``exo.lcmlog`` (both channels) when ``record_lcm``.
    Ctrl-C / SIGTERM stop early; what was logged is written."""
    from exo_drake.simulation import compute_metrics

    out = Path(out_dir) if out_dir is not None else None
    lcm_path = None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "scenario.yaml").write_text(scenario_to_yaml(scenario))
        if record_lcm:
            lcm_path = out / LCM_LOG_NAME
    ls = Lockstep(scenario, params, status_channel=status_channel,
                  command_channel=command_channel, record=lcm_path)
    from exo_drake.simulation import (SigtermAsInterrupt, atomic_save_npz,
                                      progress_bar)
    bar = progress_bar(scenario.duration) if progress else None
    interrupted = False
    wall0 = time.perf_counter()
    try:
        with SigtermAsInterrupt():
            ls.run(scenario.duration, realtime=realtime,
                   progress=(lambda t: bar.update(t - bar.n)) if bar else None)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        wall = time.perf_counter() - wall0
        if bar is not None:
            bar.close()
        ls.close()
    log = ls.collect_log()
    sim_t = float(log["t"][-1]) if len(log["t"]) else 0.0
    rtf = sim_t / wall if wall > 0 else float("inf")
    metrics = compute_metrics(scenario, log, realtime_factor=rtf,
                              duration=sim_t)
    metrics["interrupted"] = interrupted
    timing = ls.timing()
    metrics["lcm"] = {
        "wiring": "lockstep over memq://",
        "status_channel": status_channel, "command_channel": command_channel,
        "robot_fault_ticks": int(np.count_nonzero(log["bridge_fault"])),
        "status_fault_ticks": int(np.count_nonzero(log["status_fault"])),
        "lcm_events": ls.recorder.num_events if ls.recorder else None,
        "timing": timing.as_dict(),
    }
    if out is not None:
        atomic_save_npz(out / "log.npz", log)
        (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    return LockstepResult(scenario, metrics, log, timing, rtf, wall,
                          interrupted, out, lcm_path)


# -- two processes, real time ---------------------------------------------

def run_realtime(simulator: Simulator, *, period: float,
                 duration: float | None, offset: float,
                 on_tick: Callable[[int], None] | None = None,
                 realtime_rate: float = 1.0) -> TickTiming:
    """Advance ``simulator`` tick by tick to ``k * period + offset``, paced
    by ``Simulator.set_target_realtime_rate`` (the two-process mode of
    ``exo-drake hardware`` / ``sim-hardware``), for ``duration`` s (None:
    until Ctrl-C, which ends the loop normally). ``on_tick(k)`` runs after
    each tick. Returns the loop timing: wall time per tick (including the
    Simulator's pacing sleep) and lateness = wall time at which tick k's
    ``AdvanceTo`` returned minus its schedule ``wall0 + t_k / rate``.
    """
    simulator.set_target_realtime_rate(realtime_rate)
    simulator.Initialize()
    simulator.ResetStatistics()  # the pacing's wall-clock origin: now
    n = math.inf if duration is None else int(math.floor(duration / period + 1e-9))
    wall_per_tick, late = [], []
    rate = realtime_rate if realtime_rate > 0 else 1.0
    wall0 = time.perf_counter()
    k = 0
    try:
        while k <= n:
            t0 = time.perf_counter()
            simulator.AdvanceTo(k * period + offset)
            t1 = time.perf_counter()
            wall_per_tick.append(t1 - t0)
            late.append(t1 - (wall0 + (k * period + offset) / rate))
            if on_tick is not None:
                on_tick(k)
            k += 1
    except KeyboardInterrupt:
        if duration is not None:
            raise
    return TickTiming.from_samples(wall_per_tick, late, period)
