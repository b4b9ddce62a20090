"""The simulated exo and the hardware controller in ONE process, in lockstep.

``exo-drake sim-hardware``'s :class:`~exo_drake.hardware.robot_loop.RobotLoop`
and ``exo-drake hardware``'s
:class:`~exo_drake.hardware.driven_loop.ControllerLoop` share one
``DrakeLcm("memq://")`` and are called in turn; every status and command is
encoded, dispatched and decoded. Per tick: the robot publishes status k,
the controller answers with command k at once, the robot's gate latches it
at t_k + 2 % of h and the plant applies it from its step at t_k + time_step
-- the timing of the directly wired simulation, so both give the same run
bit for bit (tests/test_hardware_lockstep.py). The tick in full:
docs/architecture.md, "Lockstep in one process".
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
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from exo_drake.control.factory import make_controller
from exo_drake.hardware.auth import MessageAuth
from exo_drake.hardware.driven_loop import ControllerLoop
from exo_drake.hardware.encoder import ControllerMode
from exo_drake.hardware.interface import (COMMAND_CHANNEL, STATUS_CHANNEL,
                                          make_hardware_diagram)
from exo_drake.hardware.lcm_log import LcmLogRecorder, LogFile
from exo_drake.hardware.loop_stats import AnswerStats, TickTiming
from exo_drake.hardware.robot_loop import RobotLoop
from exo_drake.hardware.robot_safety import RobotFault
from exo_drake.hardware.sim_robot import SimRobot, make_sim_robot_diagram
from exo_drake.hardware.tick_sampler import TickSampler
from exo_drake.config.params import ExoParams, load_params
from exo_drake.runs.run_folder import (RunFolder, RunFolderError, commit,
                                      mark_complete, partial_name, save_npz,
                                      write_text)
from exo_drake.ports import (COMMAND_PORT, DIAGNOSTIC_PORTS, SENSOR_PORTS, Fault,
                             bit_counts)
from exo_drake.runs.simulation import (CONTROLLER_LOGS, STATION_LOGS,
                                       SigtermAsInterrupt, add_paper_basis,
                                       assemble_log, compute_metrics,
                                       controller_config, progress_bar)
from exo_drake.config.scenario import Scenario, scenario_to_yaml
from exo_drake.station.anthropometry import make_anthropometry
from exo_drake.station.assembly import fit_params

# What the controller side logs each tick: controller outputs and the
# decoder's outputs (the readings the controller used, its status faults).
CONTROLLER_SIGNALS = {COMMAND_PORT[0]: COMMAND_PORT[1], **DIAGNOSTIC_PORTS}
DECODER_SIGNALS = {**SENSOR_PORTS, "status_fault": 1, "valid": 1,
                   "status_sequence": 1, "enable": 1}
# Extra robot-side signals logged besides simulation.STATION_LOGS.
BRIDGE_LOGS = ("bridge_motor_torque", "bridge_fault")
LCM_LOG_NAME = "exo.lcmlog"


def scenario_controller(scenario: Scenario, params: ExoParams) -> Diagram:
    """The controller Diagram of ``scenario`` as it runs over LCM: the same
    as the direct simulation's (:func:`exo_drake.control.factory.
    make_controller` of :func:`exo_drake.runs.simulation.controller_config`:
    the scenario's ``controller``, its ``form`` included), commanding zero
    torque for ``controller: none`` or ``drive: no-drive``."""

    return make_controller(controller_config(scenario), params)


def subject_params(scenario: Scenario, params: ExoParams | None = None
                   ) -> ExoParams:
    """The exo parameters fitted to the scenario's subject, exactly as
    :func:`~exo_drake.station.make_station` fits them (``station.params``:
    link lengths, ankle height, heel and toe) -- what the controller of a
    hardware run or a replay must be given."""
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
                         timeout: float | None = None,
                         controller_mode: ControllerMode
                         = ControllerMode.TRANSPARENT) -> ControllerSide:
    """``make_hardware_diagram(params, controller=...)`` plus a
    :class:`TickSampler` of ``CONTROLLER_SIGNALS`` and ``DECODER_SIGNALS``;
    the ports of the hardware Diagram are exported unchanged."""
    b = DiagramBuilder()
    hw = b.AddNamedSystem("exo_hardware", make_hardware_diagram(
        params, controller=controller, timeout=timeout,
        controller_mode=controller_mode))
    sizes = {**CONTROLLER_SIGNALS, **DECODER_SIGNALS}
    sampler = b.AddNamedSystem("tick_sampler", TickSampler(
        sizes, period=params.control_period))
    for name in sizes:
        b.Connect(hw.GetOutputPort(name), sampler.GetInputPort(name))
    b.ExportInput(hw.GetInputPort("lcm_status"), "lcm_status")
    for i in range(hw.num_output_ports()):
        port = hw.get_output_port(i)
        b.ExportOutput(port, port.get_name())
    d = b.Build()
    d.set_name("controller_side")
    return ControllerSide(d, hw, sampler)


class Lockstep:
    """Simulated exo + hardware controller over one in-process LCM bus.

    ``controller``: the controller Diagram (default
    :func:`scenario_controller`, built with ``robot.params``, the
    subject-fitted parameters). ``record``: path of an LCM event log of
    both channels (:class:`~exo_drake.hardware.lcm_log.LcmLogRecorder`).
    ``timeout``: the controller's status watchdog (decoder and loop);
    ``robot_timeout``: the robot's command watchdog; ``robot_limits``: the
    robot side's shutdowns and position limits
    (:class:`~exo_drake.hardware.robot_safety.RobotCommandGate`). ``auth``:
    the key both sides sign and check with (default
    ``MessageAuth.ephemeral()``, a random key in memory: the messages are
    authenticated as between two processes, and the log's tags verify
    with no key file). ``robot_session``: the robot side's session
    (default random). ``diagnostics_channel``: the controller loop
    publishes each tick's ``exo_diagnostics`` there (default none).
    """

    def __init__(self, scenario: Scenario, params: ExoParams | None = None, *,
                 lcm: DrakeLcmInterface | None = None,
                 controller: Diagram | Callable[[ExoParams], Diagram] | None
                 = None,
                 status_channel: str = STATUS_CHANNEL,
                 command_channel: str = COMMAND_CHANNEL,
                 timeout: float | None = None,
                 robot_timeout: float | None = None,
                 robot_limits: bool = True,
                 record: str | Path | None = None,
                 auth: MessageAuth | None = None,
                 robot_session: int | None = None,
                 diagnostics_channel: str | None = None) -> None:
        self.scenario = scenario
        self.auth = auth if auth is not None else MessageAuth.ephemeral()
        self.lcm = lcm if lcm is not None else DrakeLcm("memq://")
        self.recorder = (LcmLogRecorder(self.lcm, record,
                                        (status_channel, command_channel))
                         if record is not None else None)
        rb = DiagramBuilder()
        self.robot: SimRobot = make_sim_robot_diagram(
            scenario, params, auth=self.auth, robot_session=robot_session,
            timeout=robot_timeout,
            robot_limits=robot_limits, builder=rb)
        p = self.params = self.robot.params
        self.period = p.control_period
        rd = self.robot.diagram
        self.robot_sinks = {
            key: LogVectorOutput(rd.GetOutputPort(port), rb, self.period)
            for key, port in {**STATION_LOGS,
                              **{k: k for k in BRIDGE_LOGS}}.items()}
        self.robot_root = rb.Build()
        self.robot_root.set_name("sim_robot_logged")
        self.robot_loop = RobotLoop(
            self.robot, lcm=self.lcm, root=self.robot_root,
            status_channel=status_channel, command_channel=command_channel,
            clock=self._robot_time)
        self.robot_sim = self.robot_loop.simulator
        if controller is None:
            controller = scenario_controller(scenario, p)
        elif not isinstance(controller, Diagram):
            controller = controller(p)
        self.controller = controller
        self.side = make_controller_side(
            p, controller=controller, timeout=timeout,
            controller_mode=controller_mode_of(scenario.controller.mode))
        self.rows: dict[int, dict] = {}   # controller tick -> samples
        self.controller_loop = ControllerLoop(
            self.side.diagram, p, lcm=self.lcm, auth=self.auth,
            status_channel=status_channel,
            command_channel=command_channel, timeout=timeout,
            clock=self._robot_time, diagnostics_channel=diagnostics_channel,
            on_tick=lambda k, ctx: self.rows.__setitem__(
                k, self.side.read_tick(ctx)))
        self.compute_s: list[float] = []
        self.lateness_s: list[float] = []

    def _robot_time(self) -> float:
        return self.robot_loop.simulator.get_context().get_time()

    @property
    def k(self) -> int:
        """The robot's next tick."""
        return self.robot_loop.k

    # -- driving -----------------------------------------------------------
    def set_dead_man(self, pressed: bool) -> None:
        """Press (True) or release (False) the robot's dead-man switch."""
        self.robot_loop.set_dead_man(pressed)

    def set_e_stop(self, pressed: bool) -> None:
        """Press (True) or release (False) the robot's e-stop."""
        self.robot_loop.set_e_stop(pressed)

    def step(self, *, controller: bool = True) -> None:
        """One tick (module doc). ``controller=False``: the controller is
        frozen (no status taken, no command sent); it answers the statuses
        it missed, in order, at its next tick."""
        r = self.robot_loop
        r.publish_status(self._robot_time())
        if controller:
            self.controller_loop.poll(0)
        r.advance_to_latch()
        r.latch_newest()
        r.advance_to_next()

    def finish(self) -> None:
        """The controller's tick for the robot's last status (so both
        sides have a sample at the final time)."""
        self.robot_loop.publish_status(self._robot_time())
        self.controller_loop.poll(0)
        self.lcm.HandleSubscriptions(0)  # the last command to the recorder

    def run(self, duration: float, *, realtime: bool = False,
            progress: Callable[[float], None] | None = None) -> None:
        """Run ticks until ``duration`` (then :meth:`finish`); records the
        per-tick wall time (and, ``realtime``, the lateness of each tick
        against its wall-clock schedule, sleeping when ahead)."""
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

    def robot_gate_state(self):
        """The robot's gate state (counts of accepted and rejected
        commands)."""
        gate = self.robot.gate
        return gate.gate_state(gate.GetMyContextFromRoot(
            self.robot_sim.get_context()))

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
        """The run as the :mod:`~exo_drake.logs.log_schema` dict, the
        same keys as the direct simulation's ``log.npz`` (plus
        ``bridge_motor_torque``, ``bridge_fault``, ``status_fault``,
        ``status_sequence``: the robot side's applied torque and faults,
        the controller side's status faults). Robot ticks the controller
        has not answered are dropped."""
        ctx = self.robot_sim.get_context()
        sink = self.robot_sinks["grf_left"].FindLog(ctx)
        t = sink.sample_times().copy()
        keep = [i for i in range(len(t)) if i in self.rows]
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


def security_block(auth: MessageAuth, loop: ControllerLoop | None = None,
                   gate_state=None) -> dict:
    """What metrics.json says about the link's authentication: the mode
    and, per side, the messages acted on and those rejected by reason."""
    out: dict = {"authenticated": bool(auth.secure), "mode": auth.describe()}
    if loop is not None:
        out["controller"] = {
            "statuses_accepted": loop.link.accepted,
            "statuses_rejected": dict(loop.link.rejected),
            "statuses_skipped": loop.num_skipped,
            "robot_sessions": loop.link.robot_sessions}
    if gate_state is not None:
        out["robot"] = {"commands_accepted": gate_state.num_accepted,
                        "commands_rejected": dict(gate_state.rejected),
                        "controller_sessions": gate_state.controller_sessions}
    return out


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
                 robot_timeout: float | None = None,
                 robot_limits: bool = True,
                 progress: bool = False,
                 overwrite: bool = False,
                 auth: MessageAuth | None = None) -> LockstepResult:
    """``exo-drake sim-hardware --lockstep``: run ``scenario`` with the
    simulated exo and the hardware controller over memq:// LCM; write the
    run folder of ``exo-drake simulate`` (scenario.yaml, log.npz,
    metrics.json) plus ``exo.lcmlog`` (both channels) when ``record_lcm``.
    ``robot_timeout`` / ``robot_limits``: the robot side's command watchdog
    and limits, ``auth`` the key (:class:`Lockstep`). The run folder is claimed as
    :func:`exo_drake.runs.simulation.run_simulation` claims it (``overwrite``).
    Ctrl-C / SIGTERM stop early; what was logged is written."""

    out = Path(out_dir) if out_dir is not None else None
    folder = RunFolder(out, overwrite=overwrite).claim() if out else None
    try:
        return _run_lockstep(scenario, out, params, realtime, record_lcm,
                             status_channel, command_channel, robot_timeout,
                             robot_limits, progress, auth)
    finally:
        if folder is not None:
            folder.release()


def _run_lockstep(scenario, out, params, realtime, record_lcm, status_channel,
                  command_channel, robot_timeout, robot_limits, progress, auth
                  ) -> LockstepResult:
    lcm_path = recording = None
    if out is not None:
        write_text(out / "scenario.yaml", scenario_to_yaml(scenario))
        if record_lcm:
            # recorded under a temporary name, renamed once the run's other
            # files are on disk (runs/run_folder.py)
            lcm_path = out / LCM_LOG_NAME
            recording = partial_name(lcm_path)
    ls = Lockstep(scenario, params, status_channel=status_channel,
                  command_channel=command_channel, record=recording,
                  robot_timeout=robot_timeout, robot_limits=robot_limits,
                  auth=auth)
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
        try:
            ls.close()
        except OSError as e:
            recording.unlink(missing_ok=True)
            raise RunFolderError(f"{lcm_path}: cannot write "
                                 f"({e.strerror or e})") from e
    log = add_paper_basis(ls.collect_log(), controller_config(scenario),
                          ls.params)
    sim_t = float(log["t"][-1]) if len(log["t"]) else 0.0
    rtf = sim_t / wall if wall > 0 else float("inf")
    metrics = compute_metrics(scenario, log, realtime_factor=rtf,
                              duration=sim_t,
                              torque_max=ls.params.limits.torque_max,
                              params=ls.params)
    metrics["interrupted"] = interrupted
    timing = ls.timing()
    metrics["lcm"] = {
        "wiring": "lockstep over memq://",
        "status_channel": status_channel, "command_channel": command_channel,
        "robot_fault_ticks": int(np.count_nonzero(log["bridge_fault"])),
        "status_fault_ticks": int(np.count_nonzero(log["status_fault"])),
        "robot_faults": bit_counts(log["bridge_fault"], RobotFault),
        "status_faults": bit_counts(log["status_fault"], Fault),
        "robot_limits": bool(robot_limits),
        "security": security_block(ls.auth, ls.controller_loop,
                                   ls.robot_gate_state()),
        "lcm_events": ls.recorder.num_events if ls.recorder else None,
        "answers": (AnswerStats.from_events(
            LogFile(recording), period=ls.period,
            status_channel=status_channel,
            command_channel=command_channel).as_dict() if lcm_path else None),
        "timing": timing.as_dict(),
    }
    if out is not None:
        try:
            save_npz(out / "log.npz", log)
            write_text(out / "metrics.json", json.dumps(metrics, indent=2))
        except RunFolderError:
            if recording is not None:
                recording.unlink(missing_ok=True)
            raise
        files = ["scenario.yaml", "log.npz", "metrics.json"]
        if lcm_path is not None:
            commit(recording, lcm_path)
            files.append(LCM_LOG_NAME)
        if not interrupted:
            mark_complete(out, files)
    return LockstepResult(scenario, metrics, log, timing, rtf, wall,
                          interrupted, out, lcm_path)
