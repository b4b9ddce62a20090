"""The controller Diagrams: WECC (Fig. 4) in its two forms, and the
simplified controller (Fig. 13).

All export exactly ``SENSOR_PORTS`` in and ``COMMAND_PORT`` +
``DIAGNOSTIC_PORTS`` out (:mod:`exo_drake.ports`), the fused forms also
``HELD_FEEDTHROUGH_PORT``; every stateful subsystem
updates at ``params.control_period`` (333 Hz), offset 0. Form "diagram" is
the reference structure, one LeafSystem per block (sensor_plausibility ->
sensor_assembly -> gait_state_machine -> stance_dynamics -> estimator ->
estimate_conditioning -> virtual_mass_qp, with haptic_reference,
friction_compensation, fault_or); form "fused" (what runs) calls the same
blocks' compiled steps in ONE LeafSystem (``wecc_tick``, ``simplified_tick``)
behind a Multiplexer and a Demultiplexer, with identical outputs. The wiring
and the timing of a tick: docs/architecture.md, "Controllers".
"""

from __future__ import annotations

from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Demultiplexer, Multiplexer

from exo_drake.control.blocks.closed_chain import ClosedChainConfig
from exo_drake.control.blocks.closed_chain_qp import ClosedChainQP
from exo_drake.control.blocks.acceleration import AccelerationEstimate
from exo_drake.control.blocks.estimate_conditioning import EstimateConditioning
from exo_drake.control.blocks.estimator_system import InteractionTorqueEstimator
from exo_drake.control.blocks.fault_or import FaultOr
from exo_drake.control.blocks.friction import FrictionCompensation
from exo_drake.control.blocks.gait_state_machine import GaitStateMachine
from exo_drake.control.blocks.haptic_reference import HapticReference
from exo_drake.control.blocks.sensor_assembly import SensorAssembly
from exo_drake.control.blocks.sensor_plausibility import SensorPlausibility
from exo_drake.control.blocks.simplified import SimplifiedController
from exo_drake.control.fused.simplified import (OUTPUT_BLOCKS as SIMPLIFIED_BLOCKS,
                                                SimplifiedTick,
                                                SimplifiedTickConfig)
from exo_drake.control.blocks.stance_dynamics import StanceDynamics
from exo_drake.control.blocks.virtual_mass_qp import VirtualMassQP
from exo_drake.control.fused.wecc import (OUTPUT_BLOCKS, SENSOR_ORDER,
                                          SENSOR_SIZES, WeccConfig, WeccTick)
from exo_drake.config.controller import (FORMS, ControllerConfig,
                                         ControllerConfigError)
from exo_drake.dynamics.whole_body import WholeBodyDynamics
from exo_drake.config.params import ExoParams
from exo_drake.ports import (COMMAND_PORT, DIAGNOSTIC_PORTS,
                             HELD_FEEDTHROUGH_PORT, LOAD_CELL_PORTS,
                             SENSOR_PORTS)

WECC_NAME = "wecc_controller"
SIMPLIFIED_NAME = "simplified_controller"


def _common(builder: DiagramBuilder, params: ExoParams,
            config: ControllerConfig, *, load_cells: bool = False):
    """Sensor plausibility (of the load cells too with ``load_cells``),
    sensor assembly, gait state machine, haptic reference, friction."""
    plaus = builder.AddNamedSystem("sensor_plausibility",
                                   SensorPlausibility(params,
                                                      load_cells=load_cells))
    for name in (*SENSOR_PORTS, *(LOAD_CELL_PORTS if load_cells else ())):
        builder.ExportInput(plaus.GetInputPort(name), name)
    sensors = builder.AddNamedSystem("sensor_assembly", SensorAssembly())
    gait = builder.AddNamedSystem(
        "gait_state_machine",
        GaitStateMachine(params,
                         use_horizontal_grf=config.use_horizontal_grf))
    haptic = builder.AddNamedSystem(
        "haptic_reference",
        HapticReference(params, mode=config.mode,
                        filter_order=config.haptic_filter_order))
    friction = builder.AddNamedSystem("friction_compensation",
                                      FrictionCompensation(params))
    for name in ("joint_position", "joint_velocity", "backpack_pitch",
                 "backpack_rate"):
        builder.Connect(plaus.GetOutputPort(name), sensors.GetInputPort(name))
    builder.Connect(plaus.GetOutputPort("joint_velocity"),
                    friction.GetInputPort("joint_velocity"))
    for name in ("grf_left", "grf_right"):
        builder.Connect(plaus.GetOutputPort(name), gait.GetInputPort(name))
    builder.Connect(sensors.GetOutputPort("q"), haptic.GetInputPort("q"))
    builder.Connect(sensors.GetOutputPort("v"), haptic.GetInputPort("v"))
    builder.Connect(gait.GetOutputPort("gait_state"),
                    haptic.GetInputPort("gait_state"))
    for name in ("gait_state", "alpha", "gamma"):
        builder.ExportOutput(gait.GetOutputPort(name), name)
    builder.ExportOutput(haptic.GetOutputPort("tau_int_desired"),
                         "tau_int_desired")
    return plaus, sensors, gait, haptic, friction


def _check_contract(diagram: Diagram, *, load_cells: bool = False) -> Diagram:
    ins = {diagram.get_input_port(i).get_name(): diagram.get_input_port(i).size()
           for i in range(diagram.num_input_ports())}
    outs = {diagram.get_output_port(i).get_name():
            diagram.get_output_port(i).size()
            for i in range(diagram.num_output_ports())}
    want_out = dict(DIAGNOSTIC_PORTS)
    want_out[COMMAND_PORT[0]] = COMMAND_PORT[1]
    if HELD_FEEDTHROUGH_PORT[0] in outs:   # the fused forms' (ports.py)
        want_out[HELD_FEEDTHROUGH_PORT[0]] = HELD_FEEDTHROUGH_PORT[1]
    want_in = dict(SENSOR_PORTS, **(LOAD_CELL_PORTS if load_cells else {}))
    if ins != want_in or outs != want_out:  # a bug here, not user error
        raise AssertionError(f"{diagram.get_name()}: ports {ins} -> {outs} "
                             "differ from exo_drake.ports")
    return diagram


def _form(config: ControllerConfig) -> str:
    """``config.form``; a one-line error naming it when it is neither
    form (a config built in code, not loaded and checked)."""
    if config.form not in FORMS:
        raise ControllerConfigError(f"form: must be one of {', '.join(FORMS)}; "
                                    f"got {config.form!r}")
    return config.form


def _export_fused(builder: DiagramBuilder, tick, blocks, *,
                  load_cells: bool = False) -> None:
    """The contract's ports around a fused tick (:class:`WeccTick`,
    :class:`SimplifiedTick`) whose state starts with the held outputs
    ``blocks`` ((name, size) in order): a Multiplexer packs the sensor ports
    (and the load cells' with ``load_cells``) into its one input, a
    Demultiplexer splits the held outputs off its state and another its
    ``feedthrough`` into ``tau_int_estimate`` and ``fault`` (C++ systems:
    no Python per tick beyond the tick's own update and feedthrough); and
    the tick's ``feedthrough_held`` (``HELD_FEEDTHROUGH_PORT``)."""
    names = list(SENSOR_ORDER) + (list(LOAD_CELL_PORTS) if load_cells else [])
    sizes = list(SENSOR_SIZES) + ([LOAD_CELL_PORTS[n] for n in LOAD_CELL_PORTS]
                                  if load_cells else [])
    mux = builder.AddNamedSystem("sensor_mux", Multiplexer(sizes))
    for i, name in enumerate(names):
        builder.ExportInput(mux.get_input_port(i), name)
    builder.Connect(mux.get_output_port(0), tick.GetInputPort("sensors"))
    held = sum(n for _, n in blocks)
    sizes = [n for _, n in blocks] + [
        tick.GetOutputPort("state").size() - held]
    demux = builder.AddNamedSystem("state_demux", Demultiplexer(sizes))
    builder.Connect(tick.GetOutputPort("state"), demux.get_input_port(0))
    split = builder.AddNamedSystem("feedthrough_demux", Demultiplexer(
        [DIAGNOSTIC_PORTS["tau_int_estimate"], DIAGNOSTIC_PORTS["fault"]]))
    builder.Connect(tick.GetOutputPort("feedthrough"), split.get_input_port(0))
    ports = {name: demux.get_output_port(i)
             for i, (name, _) in enumerate(blocks)}
    ports["tau_int_estimate"] = split.get_output_port(0)
    ports["fault"] = split.get_output_port(1)
    for name in (COMMAND_PORT[0], *DIAGNOSTIC_PORTS):
        builder.ExportOutput(ports[name], name)
    builder.ExportOutput(tick.GetOutputPort(HELD_FEEDTHROUGH_PORT[0]),
                         HELD_FEEDTHROUGH_PORT[0])


def make_wecc_controller(params: ExoParams,
                         config: ControllerConfig | None = None, *,
                         dynamics: WholeBodyDynamics | None = None,
                         solver=None) -> Diagram:
    """The WECC controller Diagram (Fig. 4; module docstring) that
    ``config`` describes (its ``kind`` aside), for ``params``.

    Args:
        params: exo parameters (checked where they were loaded).
        config: the controller's options, whole (default
            ``ControllerConfig()``): ``form`` "fused" (one LeafSystem, what
            runs) or "diagram" (one LeafSystem per block, the reference
            structure), same outputs; ``mode`` (eq. 28), GRF use, rotor
            inertia (eq. 24), estimator options (eqs. 15-19; with
            ``foot_forces: load_cells`` the Diagram takes the
            ``LOAD_CELL_PORTS`` of exo_drake.ports too), QP solver, haptic
            filter order, the double-stance model (``closed_chain``:
            control/blocks/closed_chain.py) and its numbers.
        dynamics: a :class:`WholeBodyDynamics` of ``params`` to share.
        solver: a QP solver object to use instead of ``config.solver``
            (:mod:`exo_drake.control.blocks.qp_formulation`; the bench's
            rebuilt-every-tick reference).
    """
    config = ControllerConfig() if config is None else config
    form = _form(config)
    solver = config.solver if solver is None else solver
    dynamics = dynamics if dynamics is not None else WholeBodyDynamics(params)
    load_cells = config.estimator.foot_forces == "load_cells"
    builder = DiagramBuilder()
    if form == "fused":
        tick = builder.AddNamedSystem("wecc_tick", WeccTick(
            WeccConfig.from_params(params, config, dynamics=dynamics),
            period=params.control_period, solver=solver))
        _export_fused(builder, tick, OUTPUT_BLOCKS, load_cells=load_cells)
    else:
        _wecc_systems(builder, params, config, solver=solver,
                      dynamics=dynamics)
    diagram = builder.Build()
    diagram.set_name(WECC_NAME)
    return _check_contract(diagram, load_cells=load_cells)


def _wecc_systems(builder: DiagramBuilder, params: ExoParams,
                  config: ControllerConfig, *, solver, dynamics) -> None:
    """The multi-system WECC Diagram's systems and wiring (module
    docstring), into ``builder``; with the closed chain its QP is
    :class:`ClosedChainQP` (fed the estimate in both stance models, the
    plates and the load cells the estimate used)."""
    e = config.estimator
    cc = config.double_stance == "closed_chain"
    load_cells = e.foot_forces == "load_cells"
    plaus, sensors, gait, haptic, friction = _common(
        builder, params, config, load_cells=load_cells)
    dyn = builder.AddNamedSystem("stance_dynamics",
                                 StanceDynamics(params, dynamics=dynamics))
    est = builder.AddNamedSystem(
        "estimator", InteractionTorqueEstimator(
            params, use_acceleration=e.inertia != "none", method=e.method,
            load_cells=load_cells, inertia_gain=float(e.inertia_gain),
            split=cc))
    if cc or load_cells:
        grf = builder.AddNamedSystem("grf_mux", Multiplexer([2, 2]))
        for i, name in enumerate(("grf_left", "grf_right")):
            builder.Connect(plaus.GetOutputPort(name), grf.get_input_port(i))
        builder.Connect(grf.get_output_port(0), est.GetInputPort("grf"))
    if load_cells:
        cells = builder.AddNamedSystem("load_cell_mux", Multiplexer([2, 2]))
        for i, name in enumerate(LOAD_CELL_PORTS):
            builder.Connect(plaus.GetOutputPort(name),
                            cells.get_input_port(i))
        builder.Connect(cells.get_output_port(0),
                        est.GetInputPort("load_cells"))
    if cc:
        qp = builder.AddNamedSystem("closed_chain_qp", ClosedChainQP(
            ClosedChainConfig.from_params(
                params, config.closed_chain,
                include_rotor_inertia=config.include_rotor_inertia),
            dynamics=dynamics, period=params.control_period))
        builder.Connect(sensors.GetOutputPort("q"), qp.GetInputPort("q"))
        builder.Connect(est.GetOutputPort("tau_int_estimate"),
                        qp.GetInputPort("tau_int_estimate"))
        builder.Connect(est.GetOutputPort("tau_int_stances"),
                        qp.GetInputPort("tau_int_stances"))
        builder.Connect(est.GetOutputPort("load_cells_used"),
                        qp.GetInputPort("load_cells"))
        builder.Connect(grf.get_output_port(0), qp.GetInputPort("grf"))
    else:
        qp = builder.AddNamedSystem(
            "virtual_mass_qp",
            VirtualMassQP(params, solver=solver,
                          include_rotor_inertia=config.include_rotor_inertia))
    faults = builder.AddNamedSystem("fault_or", FaultOr(5))
    builder.Connect(sensors.GetOutputPort("q"), dyn.GetInputPort("q"))
    builder.Connect(sensors.GetOutputPort("v"), dyn.GetInputPort("v"))
    builder.Connect(gait.GetOutputPort("gait_state"),
                    dyn.GetInputPort("gait_state"))
    builder.Connect(gait.GetOutputPort("alpha"), dyn.GetInputPort("alpha"))
    builder.Connect(dyn.GetOutputPort("dynamics"),
                    est.GetInputPort("dynamics"))
    builder.Connect(plaus.GetOutputPort("joint_torque_measured"),
                    est.GetInputPort("joint_torque_measured"))
    builder.Connect(gait.GetOutputPort("gamma"), est.GetInputPort("gamma"))
    builder.Connect(dyn.GetOutputPort("dynamics"), qp.GetInputPort("dynamics"))
    if e.inertia == "commanded":  # discrete state: last tick's q̈
        builder.Connect(qp.GetOutputPort("qdd_command"), est.GetInputPort("qdd"))
    elif e.inertia == "measured":
        acc = builder.AddNamedSystem(
            "acceleration_estimate",
            AccelerationEstimate(params.control_period,
                                 cutoff_hz=float(e.acceleration_cutoff_hz)))
        builder.Connect(sensors.GetOutputPort("v"), acc.GetInputPort("v"))
        builder.Connect(acc.GetOutputPort("qdd"), est.GetInputPort("qdd"))
    # Low-pass of the measured part of the estimate, slower along the
    # double-stance co-contraction pattern (docs/architecture.md,
    # "Closed-loop stability").
    cond = builder.AddNamedSystem("estimate_conditioning",
                                  EstimateConditioning(params))
    builder.Connect(dyn.GetOutputPort("dynamics"),
                    cond.GetInputPort("dynamics"))
    builder.Connect(est.GetOutputPort("tau_int_estimate"),
                    cond.GetInputPort("tau_int_estimate"))
    builder.Connect(sensors.GetOutputPort("q"), cond.GetInputPort("q"))
    builder.Connect(cond.GetOutputPort("tau_int_conditioned"),
                    qp.GetInputPort("tau_int_conditioned" if cc
                                    else "tau_int_estimate"))
    builder.Connect(haptic.GetOutputPort("tau_int_desired"),
                    qp.GetInputPort("tau_int_desired"))
    builder.Connect(sensors.GetOutputPort("v"), qp.GetInputPort("v"))
    builder.Connect(friction.GetOutputPort("tau_friction"),
                    qp.GetInputPort("tau_friction"))
    for i, src in enumerate((plaus, sensors, gait, est, qp)):
        builder.Connect(src.GetOutputPort("fault"),
                        faults.GetInputPort(f"fault_{i}"))
    builder.ExportOutput(qp.GetOutputPort("motor_torque"), COMMAND_PORT[0])
    builder.ExportOutput(est.GetOutputPort("tau_int_estimate"),
                         "tau_int_estimate")
    builder.ExportOutput(qp.GetOutputPort("qdd_command"), "qdd_command")
    builder.ExportOutput(faults.GetOutputPort("fault"), "fault")


def make_simplified_controller(params: ExoParams,
                               config: ControllerConfig | None = None
                               ) -> Diagram:
    """The simplified controller Diagram (Appendix A, Fig. 13) that
    ``config`` describes (its ``kind`` aside; default
    ``ControllerConfig()``), with the same ports as
    :func:`make_wecc_controller`: ``form`` "fused" (one LeafSystem, what
    runs) or "diagram" (one LeafSystem per block, the reference
    structure), same outputs; ``mode``, GRF use, rotor inertia, haptic
    filter order."""
    config = ControllerConfig() if config is None else config
    builder = DiagramBuilder()
    if _form(config) == "fused":
        tick = builder.AddNamedSystem("simplified_tick", SimplifiedTick(
            SimplifiedTickConfig.from_params(params, config),
            period=params.control_period))
        _export_fused(builder, tick, SIMPLIFIED_BLOCKS)
    else:
        _simplified_systems(builder, params, config)
    diagram = builder.Build()
    diagram.set_name(SIMPLIFIED_NAME)
    return _check_contract(diagram)


def _simplified_systems(builder: DiagramBuilder, params: ExoParams,
                        config: ControllerConfig) -> None:
    """The multi-system simplified Diagram's systems and wiring (module
    docstring), into ``builder``."""
    plaus, sensors, gait, haptic, friction = _common(builder, params, config)
    ctrl = builder.AddNamedSystem(
        "simplified_controller",
        SimplifiedController(
            params, include_rotor_inertia=config.include_rotor_inertia))
    faults = builder.AddNamedSystem("fault_or", FaultOr(4))
    builder.Connect(sensors.GetOutputPort("q"), ctrl.GetInputPort("q"))
    builder.Connect(sensors.GetOutputPort("v"), ctrl.GetInputPort("v"))
    builder.Connect(plaus.GetOutputPort("joint_torque_measured"),
                    ctrl.GetInputPort("joint_torque_measured"))
    builder.Connect(gait.GetOutputPort("gait_state"),
                    ctrl.GetInputPort("gait_state"))
    builder.Connect(haptic.GetOutputPort("tau_int_desired"),
                    ctrl.GetInputPort("tau_int_desired"))
    builder.Connect(friction.GetOutputPort("tau_friction"),
                    ctrl.GetInputPort("tau_friction"))
    for i, src in enumerate((plaus, sensors, gait, ctrl)):
        builder.Connect(src.GetOutputPort("fault"),
                        faults.GetInputPort(f"fault_{i}"))
    builder.ExportOutput(ctrl.GetOutputPort("motor_torque"), COMMAND_PORT[0])
    builder.ExportOutput(ctrl.GetOutputPort("tau_int_estimate"),
                         "tau_int_estimate")
    builder.ExportOutput(ctrl.GetOutputPort("qdd_command"), "qdd_command")
    builder.ExportOutput(faults.GetOutputPort("fault"), "fault")
