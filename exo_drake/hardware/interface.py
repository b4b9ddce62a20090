"""The LCM hardware interface: the same ports as the simulated station
(Drake's ``examples/hardware_sim`` pattern)::

    lcm_status -> StatusDecoder -> SENSOR_PORTS, enable, status_fault, valid,
                                   status_sequence, status_utime, has_horizontal_grf
    motor_torque, controller_fault -> CommandEncoder -> lcm_command

No LCM I/O here: the LCM-driven loop
(:class:`~exo_drake.hardware.driven_loop.ControllerLoop`) fixes each status
and publishes the command. The robot-side bridge keeps its own checks
(:mod:`~exo_drake.hardware.robot_safety`).
"""

from __future__ import annotations

from pydrake.systems.framework import Diagram, DiagramBuilder

from exo_drake.hardware.decoder import StatusDecoder
from exo_drake.hardware.diagnostics import DIAGNOSTIC_INPUTS, DiagnosticsEncoder
from exo_drake.hardware.encoder import CommandEncoder, ControllerMode
from exo_drake.hardware.tick_sampler import TickSampler
from exo_drake.config.params import ExoParams, ParamError
from exo_drake.ports import COMMAND_PORT, LOAD_CELL_PORTS, SENSOR_PORTS
# the channel names of the bus, defined with the port contract
from exo_drake.ports import COMMAND_CHANNEL, STATUS_CHANNEL  # noqa: F401


# Decoder outputs besides SENSOR_PORTS, as exposed by the interface.
STATUS_PORTS = {
    "enable": "enable",
    "status_fault": "fault",
    "valid": "valid",
    "status_sequence": "status_sequence",
    "status_utime": "status_utime",
    "has_horizontal_grf": "has_horizontal_grf",
}
_INPUTS = ("lcm_status", COMMAND_PORT[0], "controller_fault")


def check_channels(status_channel: str, command_channel: str) -> None:
    """ParamError unless both channel names are non-empty strings that
    differ."""
    for name, ch in (("status_channel", status_channel),
                     ("command_channel", command_channel)):
        if not isinstance(ch, str) or not ch:
            raise ParamError(f"{name}: must be a non-empty string, got {ch!r}")
    if status_channel == command_channel:
        raise ParamError(f"status_channel and command_channel must differ, "
                         f"both are {status_channel!r}")


def make_hardware_interface(
        builder: DiagramBuilder, params: ExoParams, *,
        timeout: float | None = None,
        controller_mode: ControllerMode = ControllerMode.TRANSPARENT,
        export: bool = False) -> dict:
    """Add the decoder and the encoder to ``builder``; return their ports
    by name.

    The returned dict maps every name of ``SENSOR_PORTS``, of the optional
    ``LOAD_CELL_PORTS`` (NaN when the status has no load cells) and of
    ``STATUS_PORTS`` and ``"lcm_command"`` to an ``OutputPort``, and
    ``"lcm_status"``, ``"motor_torque"`` and ``"controller_fault"``
    (optional: unconnected means no controller fault) to an ``InputPort``.
    With ``export=True`` all of them are also exported from the builder
    under those names. ``timeout``: status watchdog, default 3 control
    periods.
    """
    decoder = builder.AddNamedSystem(
        "status_decoder", StatusDecoder(params, timeout=timeout))
    encoder = builder.AddNamedSystem(
        "command_encoder",
        CommandEncoder(params, controller_mode=controller_mode))
    for name, src in (("status_fault", "fault"), ("valid", "valid"),
                      ("status_sequence", "status_sequence"),
                      ("status_utime", "status_utime")):
        builder.Connect(decoder.GetOutputPort(src), encoder.GetInputPort(name))
    ports = {name: decoder.GetOutputPort(name)
             for name in (*SENSOR_PORTS, *LOAD_CELL_PORTS)}
    ports.update({name: decoder.GetOutputPort(src)
                  for name, src in STATUS_PORTS.items()})
    ports["lcm_status"] = decoder.GetInputPort("lcm_status")
    ports["lcm_command"] = encoder.GetOutputPort("lcm_command")
    ports[COMMAND_PORT[0]] = encoder.GetInputPort(COMMAND_PORT[0])
    ports["controller_fault"] = encoder.GetInputPort("controller_fault")
    if export:
        for name, port in ports.items():
            if name in _INPUTS:
                builder.ExportInput(port, name)
            else:
                builder.ExportOutput(port, name)
    return ports


def make_hardware_station(
        params: ExoParams, *, timeout: float | None = None,
        controller_mode: ControllerMode = ControllerMode.TRANSPARENT
) -> Diagram:
    """The hardware stand-in for the simulated station, as a Diagram
    (``MakeHardwareStation(hardware=True)``): outputs SENSOR_PORTS,
    STATUS_PORTS and ``lcm_command``; inputs ``lcm_status``,
    ``motor_torque`` and ``controller_fault``."""
    builder = DiagramBuilder()
    make_hardware_interface(builder, params, timeout=timeout,
                            controller_mode=controller_mode, export=True)
    diagram = builder.Build()
    diagram.set_name("exo_hardware_station")
    return diagram


def make_hardware_diagram(
        params: ExoParams, *, controller: Diagram,
        timeout: float | None = None,
        controller_mode: ControllerMode = ControllerMode.TRANSPARENT
) -> Diagram:
    """The controller Diagram running the real exo over LCM.

    ``controller`` must have the input ports ``SENSOR_PORTS`` and the
    outputs ``motor_torque`` and ``fault`` (its other outputs, the
    diagnostics, are exported unchanged). Exported input: ``lcm_status``
    (the received message, fixed by the loop). Exported outputs: every
    controller output, every SENSOR_PORTS and STATUS_PORTS name,
    ``lcm_command`` (the message the loop publishes) and, when the
    controller has the diagnostic outputs the
    :class:`~exo_drake.hardware.diagnostics.DiagnosticsEncoder` reads (both
    controller Diagrams do), ``lcm_diagnostics`` (the tick's
    ``exo_diagnostics``, which the loop publishes if asked to), from the
    controller's outputs sampled by a
    :class:`~exo_drake.hardware.tick_sampler.TickSampler` (the values of
    tick k as every log of the project records them).
    """
    missing = [n for n in SENSOR_PORTS if not controller.HasInputPort(n)]
    missing += [n for n in (COMMAND_PORT[0], "fault")
                if not controller.HasOutputPort(n)]
    if missing:
        raise ValueError(
            f"controller: Diagram {controller.get_name()!r} lacks the ports "
            f"{missing} of the exo_drake.ports contract")
    builder = DiagramBuilder()
    ports = make_hardware_interface(builder, params, timeout=timeout,
                                    controller_mode=controller_mode)
    ctrl = builder.AddSystem(controller)
    for name in SENSOR_PORTS:
        builder.Connect(ports[name], ctrl.GetInputPort(name))
    for name in LOAD_CELL_PORTS:   # a controller that takes the load cells
        if controller.HasInputPort(name):
            builder.Connect(ports[name], ctrl.GetInputPort(name))
    builder.Connect(ctrl.GetOutputPort(COMMAND_PORT[0]), ports[COMMAND_PORT[0]])
    builder.Connect(ctrl.GetOutputPort("fault"), ports["controller_fault"])
    builder.ExportInput(ports["lcm_status"], "lcm_status")
    exported = set()
    for i in range(ctrl.num_output_ports()):
        port = ctrl.get_output_port(i)
        builder.ExportOutput(port, port.get_name())
        exported.add(port.get_name())
    for name, port in ports.items():
        if name in _INPUTS or name in exported:
            continue
        builder.ExportOutput(port, name)
    if all(controller.HasOutputPort(n) for n in DIAGNOSTIC_INPUTS):
        # the values of tick k as the logs record them (TickSampler)
        sampler = builder.AddNamedSystem("diagnostics_sampler", TickSampler(
            DIAGNOSTIC_INPUTS, period=params.control_period))
        diag = builder.AddNamedSystem("diagnostics_encoder",
                                      DiagnosticsEncoder())
        for name in DIAGNOSTIC_INPUTS:
            builder.Connect(ctrl.GetOutputPort(name),
                            sampler.GetInputPort(name))
            builder.Connect(sampler.GetOutputPort(name),
                            diag.GetInputPort(name))
        builder.Connect(ports["lcm_command"], diag.GetInputPort("lcm_command"))
        builder.ExportOutput(diag.GetOutputPort("lcm_diagnostics"),
                             "lcm_diagnostics")
    diagram = builder.Build()
    diagram.set_name("exo_hardware")
    return diagram
