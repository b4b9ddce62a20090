"""Station + controller -> Simulator -> run folder (scenario, log, metrics).

The controller comes from :func:`exo_drake.control.factory.make_controller`;
``controller: none`` commands zero torque with a WECC Diagram observing, so
the log carries the whole-body estimate (Appendix A). The folder holds
``scenario.yaml`` (first), ``log.npz`` and ``metrics.json``; the log is
checkpointed every ``checkpoint_s`` and written at any end, Ctrl-C and
SIGTERM included.
"""

from __future__ import annotations

import dataclasses as dc
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from pydrake.geometry import (Meshcat, MeshcatVisualizer,
                              MeshcatVisualizerParams, Role)
from pydrake.multibody.meshcat import ContactVisualizer, ContactVisualizerParams
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Multiplexer
from pydrake.visualization import VisualizationConfig
from tqdm import tqdm

from exo_drake.logs.metrics import summarize
from exo_drake.logs.stability import stability_indicators, verdict
from exo_drake.control.reestimate import (add_inertia_estimate,
                                           add_whole_body_estimate)
from exo_drake.control.factory import (ControllerConfig, EstimatorOptions,
                                       make_controller)
from exo_drake.config.params import ExoParams
from exo_drake.ports import (COMMAND_PORT, HELD_FEEDTHROUGH_PORT,
                             LOAD_CELL_PORTS, SENSOR_PORTS, bit_counts,
                             block_slices)
from exo_drake.runs.diagram_release import release_diagram, return_freed_memory
from exo_drake.runs.interrupts import SigtermAsInterrupt, is_interrupt
from exo_drake.runs.log_drain import (LogDrain, held_tail, port_reader,
                                      late_tail)
from exo_drake.runs.run_folder import (RunFolder, mark_complete, save_npz,
                                      write_text)
from exo_drake.runs.saturation import saturation_counts
from exo_drake.runs.scene import add_scene_overlay
from exo_drake.runs.viewer import start_meshcat
from exo_drake.config.scenario import Scenario, scenario_to_yaml
from exo_drake.station import make_station
from exo_drake.station.truth_kernels import TRUTH_PORTS

# log key -> (side, port name); side "station" or "controller".
# What a finished run writes into its folder (marked complete after them).
RUN_FOLDER_FILES = ("scenario.yaml", "log.npz", "metrics.json")
STATION_LOGS = {
    "joint_position": "joint_position",
    "joint_velocity": "joint_velocity",
    "backpack_pitch": "backpack_pitch",
    "backpack_rate": "backpack_rate",
    "grf_left": "grf_left",
    "grf_right": "grf_right",
    "tau_int_true": "tau_int_true",
    "human_joint_torque": "human_joint_torque",
    "human_q": "human_q",
    "joint_torque_measured": "joint_torque_measured",
    "tau_int_joint_true": "tau_int_joint_true",
    "tau_int_fly_true": "tau_int_fly_true",
}
CONTROLLER_LOGS = {
    "tau_int_estimate": "tau_int_estimate",
    "tau_int_desired": "tau_int_desired",
    "motor_torque": COMMAND_PORT[0],
    "gait_state": "gait_state",
    "alpha": "alpha",
    "gamma": "gamma",
    "fault": "fault",
    "qdd_command": "qdd_command",
}
# The controller's direct feedthrough, in the order of HELD_FEEDTHROUGH_PORT:
# logged from that port, one tick late, when the controller has it.
HELD_LOGS = ("tau_int_estimate", "fault")


@dc.dataclass
class BuiltSimulation:
    """The wired Diagram and the handles a run needs."""

    diagram: Any
    station: Any
    controller: Any          # the controller (or observer) Diagram
    sink: Any                # the one VectorLogSink of every logged signal
    log_slices: dict         # log key -> its columns in the sink's rows
    meshcat: Any = None
    visualizer: Any = None   # the first Meshcat visualizer (it records)
    late: slice | None = None    # columns logged one tick late (HELD_LOGS)
    sampled_late: tuple = ()     # STATION_LOGS keys one tick late (sampler
    #                              at the tick, station.sensors_at_tick)


@dc.dataclass
class SimulationResult:
    scenario: Scenario
    metrics: dict
    log: dict
    realtime_factor: float
    wall_time: float
    interrupted: bool
    out_dir: Path | None


def controller_config(scenario: Scenario) -> ControllerConfig:
    """The :class:`~exo_drake.control.factory.ControllerConfig` that runs for
    ``scenario``: its ``controller`` section, as an observer (zero
    command, the estimate still logged) also with ``drive: no-drive``, the
    horizontal GRFs only with force plates (``sensors.grf_mode``). The one
    place these are derived (simulation, lockstep, hardware, replay)."""
    c = scenario.controller
    return dc.replace(
        c, observer=c.observer or scenario.drive == "no-drive",
        use_horizontal_grf=(c.use_horizontal_grf
                            and scenario.sensors.grf_mode == "force_plate"))


def add_visualization(builder: DiagramBuilder, station, meshcat: Meshcat,
                      config: VisualizationConfig) -> list:
    """The Meshcat visualizers ``config`` (the scenario's
    ``visualization``, Drake's ``VisualizationConfig``) asks for, on the
    station's exported ``query_object`` and ``contact_results``:
    illustration and proximity geometry, contact forces. (Drake's
    ``ApplyVisualizationConfig`` needs the plant in ``builder``; here it is
    inside the station Diagram.) Returns them, the first one records."""
    query = station.GetOutputPort("query_object")
    out = []
    for role, on, color, prefix in (
            (Role.kIllustration, config.publish_illustration,
             config.default_illustration_color, "visualizer"),
            (Role.kProximity, config.publish_proximity,
             config.default_proximity_color, "proximity")):
        if on:
            out.append(MeshcatVisualizer.AddToBuilder(
                builder, query, meshcat, MeshcatVisualizerParams(
                    role=role, publish_period=config.publish_period,
                    default_color=color, prefix=prefix,
                    delete_on_initialization_event=(
                        config.delete_on_initialization_event),
                    enable_alpha_slider=config.enable_alpha_sliders,
                    initial_alpha_slider_value=(
                        config.initial_proximity_alpha
                        if role == Role.kProximity else 1.0))))
    if config.publish_contacts:
        out.append(ContactVisualizer.AddToBuilder(
            builder, station.GetOutputPort("contact_results"), query,
            meshcat, ContactVisualizerParams(
                publish_period=config.publish_period,
                delete_on_initialization_event=(
                    config.delete_on_initialization_event))))
    return out


def build_simulation(scenario: Scenario, params: ExoParams | None = None, *,
                     meshcat=None,
                     controller: ControllerConfig | None = None
                     ) -> BuiltSimulation:
    """Station + controller Diagram + loggers at the control period; the
    controller ``controller`` describes (None: the scenario's,
    :func:`controller_config`); with ``meshcat``, the visualizers of the
    scenario's ``visualization`` (:func:`add_visualization`) and the scene
    overlay (:mod:`exo_drake.runs.scene`: treadmill, cuff and ground force
    arrows, the interaction torque's colour)."""
    builder = DiagramBuilder()
    config = controller if controller is not None else controller_config(
        scenario)
    # The sensors at the tick (no simulator step of their own) under the
    # fused controller, whose estimate the log takes from its held copy;
    # the multi-system Diagram's estimate is computed at the log's instant
    # from the sensors and its blocks' states together: it keeps the
    # sampler half a step before the tick.
    station = make_station(scenario, params, builder=builder,
                           sample_at_tick=config.form == "fused")
    sd = station.diagram
    p = station.params  # subject-fitted link lengths: the controller's model
    ctrl = builder.AddNamedSystem("controller", make_controller(config, p))
    for name in SENSOR_PORTS:
        builder.Connect(sd.GetOutputPort(name), ctrl.GetInputPort(name))
    for name in LOAD_CELL_PORTS:   # optional: only a controller that takes them
        if ctrl.HasInputPort(name):
            builder.Connect(sd.GetOutputPort(name), ctrl.GetInputPort(name))
    builder.Connect(ctrl.GetOutputPort(COMMAND_PORT[0]),
                    sd.GetInputPort(COMMAND_PORT[0]))
    # One log of every signal: a C++ Multiplexer into one sink at the
    # control period (one publish event per tick instead of one per signal,
    # docs/performance.md); a fused controller's feedthrough from its held
    # copy, one tick late (no Python at the log's publish; the drain moves
    # it back to its tick: runs/log_drain.py).
    held = (ctrl.GetOutputPort(HELD_FEEDTHROUGH_PORT[0])
            if ctrl.HasOutputPort(HELD_FEEDTHROUGH_PORT[0]) else None)
    logged = ([(key, sd.GetOutputPort(port))
               for key, port in STATION_LOGS.items()]
              + [(key, ctrl.GetOutputPort(port))
                 for key, port in CONTROLLER_LOGS.items()
                 if held is None or key not in HELD_LOGS])
    inputs = [port for _, port in logged] + ([held] if held is not None
                                            else [])
    mux = builder.AddNamedSystem("log_signals", Multiplexer(
        [port.size() for port in inputs]))
    for i, port in enumerate(inputs):
        builder.Connect(port, mux.get_input_port(i))
    sink = LogVectorOutput(mux.get_output_port(), builder,
                           p.control_period)
    sink.set_name("log")
    blocks = [(key, port.size()) for key, port in logged]
    if held is not None:
        blocks += [(key, ctrl.GetOutputPort(CONTROLLER_LOGS[key]).size())
                   for key in HELD_LOGS]
    log_slices = block_slices(blocks)
    late = (slice(log_slices[HELD_LOGS[0]].start,
                  log_slices[HELD_LOGS[-1]].stop) if held is not None
            else None)
    visualizers = (add_visualization(builder, sd, meshcat,
                                     scenario.visualization)
                   if meshcat is not None else [])
    if meshcat is not None:  # treadmill, force arrows, torque colours
        add_scene_overlay(builder, station, meshcat,
                          publish_period=scenario.visualization.publish_period)
    visualizer = next((v for v in visualizers
                       if isinstance(v, MeshcatVisualizer)), None)
    diagram = builder.Build()
    diagram.set_name("simulation")
    # A sampler at the tick holds, at the log's publish of t_k, the sample
    # of t_(k−1): its columns are one tick late too.
    sampled = set(SENSOR_PORTS) | set(TRUTH_PORTS) | set(LOAD_CELL_PORTS)
    sampled_late = (tuple(k for k, port in STATION_LOGS.items()
                          if port in sampled)
                    if station.sensors_at_tick else ())
    if sampled_late and held is None:
        raise ValueError("sensors at the tick need the controller's held "
                         "feedthrough port")
    return BuiltSimulation(diagram, station, ctrl, sink, log_slices, meshcat,
                           visualizer, late, sampled_late)


def collect_log(sim: BuiltSimulation, drain: LogDrain) -> dict[str, np.ndarray]:
    """The logs so far as the :mod:`~exo_drake.logs.log_schema` dict: the
    sink's new rows moved into ``drain`` (:func:`log_drain`), then views
    of its block (``q``, ``v`` stacked from two signals each), which stay
    valid after the simulator is gone; ``np.savez`` writes a view's values
    as it writes a copy's."""
    drain.drain()
    rows, t = drain.rows()
    raw = {key: rows[:, cols] for key, cols in sim.log_slices.items()}
    return assemble_log(raw, t, sim.station.scenario)


def log_drain(sim: BuiltSimulation, root_context,
              duration: float) -> LogDrain:
    """A :class:`~exo_drake.runs.log_drain.LogDrain` of the simulation's
    sink, sized for ``duration`` s of control ticks."""
    period = sim.station.params.control_period
    keys, parts = [], []   # columns one tick late and their readers
    if sim.sampled_late:
        keys += sim.sampled_late
        parts.append(port_reader(sim.station.diagram,
                                 [STATION_LOGS[k] for k in sim.sampled_late]))
    if sim.late is not None:
        keys += HELD_LOGS
        parts.append(held_tail(sim.controller,
                               live=[CONTROLLER_LOGS[k] for k in HELD_LOGS],
                               held=HELD_FEEDTHROUGH_PORT[0]))
    late = tail = None
    if parts:
        late = np.concatenate([np.arange(sim.log_slices[k].start,
                                         sim.log_slices[k].stop)
                               for k in keys])
        tail = late_tail(sim.station, root_context, parts)
    return LogDrain(sim.sink, root_context,
                    width=sim.sink.get_input_port().size(),
                    rows=int(math.ceil(duration / period)) + 2,
                    late=late, tail=tail)


def assemble_log(raw: dict, t: np.ndarray, scenario: Scenario
                 ) -> dict[str, np.ndarray]:
    """The :mod:`~exo_drake.logs.log_schema` dict from the logged
    signals ``raw`` (keys of ``STATION_LOGS`` and ``CONTROLLER_LOGS``, rows
    = control ticks at times ``t``); also used by the LCM lockstep run."""
    n = min(len(t), *(len(v) for v in raw.values()))
    raw = {k: v[:n] for k, v in raw.items()}
    out = {
        "t": t[:n],
        "q": np.column_stack([raw["backpack_pitch"], raw["joint_position"]]),
        "v": np.column_stack([raw["backpack_rate"], raw["joint_velocity"]]),
    }
    for key in ("grf_left", "grf_right", "tau_int_true", "human_joint_torque",
                "human_q", "joint_torque_measured", "tau_int_estimate",
                "tau_int_desired", "motor_torque", "qdd_command"):
        out[key] = raw[key]
    if controller_config(scenario).observer:
        out["motor_torque"] = np.zeros_like(out["motor_torque"])
    for key in ("gait_state", "alpha", "gamma", "fault"):
        out[key] = raw[key][:, 0]
    for key in ("tau_int_joint_true", "tau_int_fly_true"):
        if key in raw:   # the felt torque and the person's net force
            out[key] = raw[key]
    return out


def add_paper_basis(log: dict, config: ControllerConfig,
                    params: ExoParams) -> dict:
    """Set (in place) ``log["tau_int_estimate_wb"]``: the paper's
    whole-body estimate (eqs. 15-19 with the inertial term neglected), the
    basis of Tables VI/VIII for every condition (Appendix A) -- the online
    estimate where ``config`` ran that estimator (WECC, and WECC as the
    observer of no controller), else computed offline from the logged
    sensors -- and ``log["tau_int_estimate_wb_inertia"]``, the same with
    the measured inertial term (control/reestimate.py, Section VI).
    ``params``: the subject-fitted exo."""
    if config.kind == "wecc" and config.estimator == EstimatorOptions():
        log["tau_int_estimate_wb"] = np.array(log["tau_int_estimate"], copy=True)
    else:
        add_whole_body_estimate(log, params)
    if len(log["t"]) > 1:
        add_inertia_estimate(log, params)
    return log


def compute_metrics(scenario: Scenario, log: dict, *, realtime_factor: float,
                    duration: float, torque_max: float | None = None,
                    params: ExoParams | None = None) -> dict:
    """The ``metrics.json`` dict (schema kept stable; ``faults``: ticks with
    any fault bit, ``fault_ticks_by_bit``: ticks per bit name (ports.Fault);
    ``saturated_ticks``:
    ticks with a motor command at ``torque_max``, default
    ``limits.torque_max`` of the default parameters, 80 Nm, and
    ``saturated_ticks_needed``, ``saturated_ticks_double_stance``
    (:func:`~exo_drake.runs.saturation.saturation_counts`; ``params``: the subject-fitted exo whose
    kinematics close the chain, default the default parameters);
    ``stability``: :func:`~exo_drake.logs.stability.stability_indicators`
    and their :func:`~exo_drake.logs.stability.verdict`)."""
    if torque_max is None:
        torque_max = ExoParams().limits.torque_max

    m = {"subject": scenario.subject.name,
         "controller": scenario.controller_name,
         "mode": scenario.controller.mode, "drive": scenario.drive,
         "duration_s": float(duration),
         "realtime_factor": float(realtime_factor)}
    if len(log["t"]) >= 2:
        m.update(summarize(log, scenario.subject.body_mass))
    m["max_abs_motor_torque_nm"] = float(np.max(np.abs(log["motor_torque"]))) \
        if len(log["t"]) else 0.0
    m["faults"] = int(np.count_nonzero(log["fault"])) if len(log["t"]) else 0
    m["fault_ticks_by_bit"] = bit_counts(log["fault"][:len(log["t"])], zeros=True)
    (m["saturated_ticks"], m["saturated_ticks_needed"],
     m["saturated_ticks_double_stance"]) = saturation_counts(
        log, torque_max, params)
    if len(log["t"]):
        ind = stability_indicators(log, period=ExoParams().control_period,
                                   torque_max=torque_max)
        stable, tripped, worst = verdict(ind)
        m["stability"] = ind | {"stable": stable, "tripped": tripped,
                                "worst_ratio": worst if math.isfinite(worst)
                                else None}
    return m


def progress_bar(duration: float):
    """A tqdm bar in simulated seconds (``bar.update(dt)``, ``close()``)."""
    return tqdm(total=duration, unit="sim s", leave=False,
                bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} s")


def run_simulation(scenario: Scenario, *, out_dir: str | Path | None = None,
                   params: ExoParams | None = None, progress: bool = False,
                   meshcat=None, record_html: str | Path | None = None,
                   checkpoint_s: float = 10.0,
                   chunk_s: float = 0.25,
                   controller: ControllerConfig | None = None,
                   overwrite: bool = False) -> SimulationResult:
    """Simulate ``scenario`` headless; write the run folder if ``out_dir``.
    ``controller``: as :func:`build_simulation` (None: the scenario's;
    ``controller.form: diagram`` in the scenario runs WECC as the
    multi-system Diagram). The simulator is the scenario's
    ``simulator_config`` (Drake's ``ApplySimulatorConfig``).

    The run folder is claimed first (:class:`~exo_drake.runs.run_folder.
    RunFolder`: locked while the run writes; refused if it already holds a
    run unless ``overwrite``); :class:`~exo_drake.runs.run_folder.RunFolderError`
    names the folder or file that cannot be used or written.

    Ctrl-C / SIGTERM stop the run early: what was logged is written and the
    result has ``interrupted=True``.
    """
    out = Path(out_dir) if out_dir is not None else None
    folder = RunFolder(out, overwrite=overwrite).claim() if out else None
    try:
        if out is not None:
            write_text(out / "scenario.yaml", scenario_to_yaml(scenario))
        return _run(scenario, out, params, progress, meshcat, record_html,
                    checkpoint_s, chunk_s, controller)
    finally:
        if folder is not None:
            folder.release()


def _run(scenario, out, params, progress, meshcat, record_html, checkpoint_s,
         chunk_s, controller) -> SimulationResult:
    if record_html is not None and meshcat is None:
        meshcat = start_meshcat()
    sim = build_simulation(scenario, params, meshcat=meshcat,
                           controller=controller)
    simulator = Simulator(sim.diagram)
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    root = simulator.get_mutable_context()
    sim.station.set_initial_state(root, 0.0)
    if sim.visualizer is not None:   # a replay for --record and the browser
        sim.visualizer.StartRecording()
    simulator.Initialize()
    drain = log_drain(sim, root, scenario.duration)
    bar = progress_bar(scenario.duration) if progress else None
    interrupted = False
    wall0 = time.perf_counter()
    next_ckpt = checkpoint_s
    t = 0.0
    try:
        with SigtermAsInterrupt():
            while t < scenario.duration - 1e-12:
                t = min(scenario.duration, t + chunk_s)
                simulator.AdvanceTo(t)
                drain.drain()
                if bar is not None:
                    bar.update(t - bar.n)
                if out is not None and t >= next_ckpt:
                    save_npz(out / "log.npz", collect_log(sim, drain))
                    next_ckpt += checkpoint_s
    except KeyboardInterrupt:
        interrupted = True
    except SystemError as e:
        if not is_interrupt(e):
            raise
        interrupted = True
    finally:
        wall = time.perf_counter() - wall0
        if bar is not None:
            bar.close()
        sim_t = root.get_time()
        rtf = sim_t / wall if wall > 0 else float("inf")
        # A second stop while the log is gathered or written (Ctrl-C again,
        # a cluster's stop that lands late) must not lose it: done once more.
        try:
            raw = collect_log(sim, drain)
        except (KeyboardInterrupt, SystemError) as e:
            if not is_interrupt(e):
                raise
            interrupted = True
            raw = collect_log(sim, drain)
        # The log is the drain's; the simulator (its context, the sink's
        # last rows) is released before the analysis, whose temporaries
        # are the trial's peak (docs/performance.md, "A trial's peak
        # memory: the log and the analysis").
        del simulator, root, drain
        return_freed_memory()

        def finish():
            log = add_paper_basis(dict(raw),
                                  controller or controller_config(scenario),
                                  sim.station.params)
            metrics = compute_metrics(
                scenario, log, realtime_factor=rtf, duration=sim_t,
                torque_max=sim.station.params.limits.torque_max,
                params=sim.station.params)
            metrics["interrupted"] = interrupted
            if out is not None:
                save_npz(out / "log.npz", log)
                write_text(out / "metrics.json", json.dumps(metrics, indent=2))
                if not interrupted:
                    mark_complete(out, RUN_FOLDER_FILES)
            return log, metrics

        try:
            log, metrics = finish()
        except (KeyboardInterrupt, SystemError) as e:
            if not is_interrupt(e):
                raise
            interrupted = True
            log, metrics = finish()
        if sim.visualizer is not None:
            sim.visualizer.StopRecording()
            sim.visualizer.PublishRecording()
            if record_html is not None:
                Path(record_html).write_text(meshcat.StaticHtml())
        else:   # freed on return, not kept for the process's life
            release_diagram(sim.diagram)
    return SimulationResult(scenario, metrics, log, rtf, wall, interrupted, out)
