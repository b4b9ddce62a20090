"""The LCM hardware interface: the same ports as the simulated station.

In the pattern of Drake's ``examples/hardware_sim`` (``MakeHardwareStation``
with ``hardware=True``): the real exo is replaced by an LCM-only Diagram
whose output and input ports have the station's names, so the controller
Diagram is identical in simulation and on hardware::

    LcmInterfaceSystem(lcm)            pumps the LCM bus
    LcmSubscriberSystem(EXO_STATUS) -> StatusDecoder -> SENSOR_PORTS, enable,
                                       status_fault, valid, status_sequence,
                                       status_utime, has_horizontal_grf
    motor_torque, controller_fault -> CommandEncoder -> LcmPublisherSystem
                                                        (EXO_COMMAND, every
                                                        control period, 1% of
                                                        a period after the
                                                        tick)

The URL defaults to ``memq://null`` (no network). LCM is unauthenticated:
anyone on the bus can publish a status or a command, so the robot-side
bridge must keep its own enable/dead-man check, torque limit and command
watchdog.
"""

from __future__ import annotations

from pydrake.lcm import DrakeLcm, DrakeLcmInterface
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.lcm import (LcmInterfaceSystem, LcmPublisherSystem,
                                 PySerializer)

from exo_drake.hardware.decoder import StatusDecoder
from exo_drake.hardware.encoder import CommandEncoder, ControllerMode
from exo_drake.hardware.lcmtypes import exo_command, exo_status
from exo_drake.hardware.serializer import make_safe_subscriber
from exo_drake.params import ExoParams
from exo_drake.ports import COMMAND_PORT, SENSOR_PORTS

DEFAULT_LCM_URL = "memq://null"
STATUS_CHANNEL = "EXO_STATUS"
COMMAND_CHANNEL = "EXO_COMMAND"

# The command is published this fraction of a control period after each
# tick. Drake's Simulator runs the publish events of time t *before* the
# update events of time t, so a publisher at offset 0 would send the command
# computed one tick earlier; with this offset the command sent at t + 30 us
# answers the status the decoder and the controller processed at tick t.
PUBLISH_OFFSET_FRACTION = 0.01

# Decoder outputs besides SENSOR_PORTS, as exposed by the interface.
STATUS_PORTS = {
    "enable": "enable",
    "status_fault": "fault",
    "valid": "valid",
    "status_sequence": "status_sequence",
    "status_utime": "status_utime",
    "has_horizontal_grf": "has_horizontal_grf",
}


def make_hardware_interface(
        builder: DiagramBuilder, params: ExoParams, *,
        lcm: DrakeLcmInterface | LcmInterfaceSystem,
        status_channel: str = STATUS_CHANNEL,
        command_channel: str = COMMAND_CHANNEL,
        timeout: float | None = None,
        controller_mode: ControllerMode = ControllerMode.TRANSPARENT,
        export: bool = False) -> dict:
    """Add the LCM interface to ``builder``; return its ports by name.

    ``lcm`` is a ``DrakeLcm`` (an ``LcmInterfaceSystem`` pumping it is added
    to the builder) or an ``LcmInterfaceSystem`` already in the builder.
    The returned dict maps every name of ``SENSOR_PORTS`` and of
    ``STATUS_PORTS`` and ``"lcm_command"`` to an ``OutputPort``, and
    ``"motor_torque"`` and ``"controller_fault"`` (optional: unconnected
    means no controller fault) to an ``InputPort``. With ``export=True`` all
    of them are also exported from the builder under those names.
    ``timeout``: status watchdog, default 3 control periods.
    """
    if isinstance(lcm, LcmInterfaceSystem):
        lcm_system = lcm
    else:
        lcm_system = builder.AddNamedSystem("lcm_interface",
                                            LcmInterfaceSystem(lcm))
    subscriber = builder.AddNamedSystem(
        "status_subscriber",
        make_safe_subscriber(status_channel, exo_status, lcm_system))
    decoder = builder.AddNamedSystem(
        "status_decoder", StatusDecoder(params, timeout=timeout))
    encoder = builder.AddNamedSystem(
        "command_encoder",
        CommandEncoder(params, controller_mode=controller_mode))
    publisher = builder.AddNamedSystem(
        "command_publisher",
        LcmPublisherSystem(command_channel, PySerializer(exo_command),
                           lcm_system, params.control_period,
                           PUBLISH_OFFSET_FRACTION * params.control_period))
    builder.Connect(subscriber.get_output_port(),
                    decoder.GetInputPort("lcm_status"))
    for name, src in (("status_fault", "fault"), ("valid", "valid"),
                      ("status_sequence", "status_sequence"),
                      ("status_utime", "status_utime")):
        builder.Connect(decoder.GetOutputPort(src), encoder.GetInputPort(name))
    builder.Connect(encoder.GetOutputPort("lcm_command"),
                    publisher.get_input_port())

    ports = {name: decoder.GetOutputPort(name) for name in SENSOR_PORTS}
    ports.update({name: decoder.GetOutputPort(src)
                  for name, src in STATUS_PORTS.items()})
    ports["lcm_command"] = encoder.GetOutputPort("lcm_command")
    ports[COMMAND_PORT[0]] = encoder.GetInputPort(COMMAND_PORT[0])
    ports["controller_fault"] = encoder.GetInputPort("controller_fault")
    if export:
        for name, port in ports.items():
            if name in (COMMAND_PORT[0], "controller_fault"):
                builder.ExportInput(port, name)
            else:
                builder.ExportOutput(port, name)
    return ports


def make_hardware_station(
        params: ExoParams, *, lcm: DrakeLcmInterface,
        status_channel: str = STATUS_CHANNEL,
        command_channel: str = COMMAND_CHANNEL,
        timeout: float | None = None,
        controller_mode: ControllerMode = ControllerMode.TRANSPARENT
) -> Diagram:
    """The LCM-only stand-in for the simulated station, as a Diagram
    (``MakeHardwareStation(hardware=True)``): outputs SENSOR_PORTS,
    STATUS_PORTS and ``lcm_command``; inputs ``motor_torque`` and
    ``controller_fault``."""
    builder = DiagramBuilder()
    make_hardware_interface(builder, params, lcm=lcm,
                            status_channel=status_channel,
                            command_channel=command_channel, timeout=timeout,
                            controller_mode=controller_mode, export=True)
    diagram = builder.Build()
    diagram.set_name("exo_hardware_station")
    return diagram


def make_hardware_diagram(
        params: ExoParams, *, controller: Diagram,
        lcm_url: str = DEFAULT_LCM_URL,
        lcm: DrakeLcmInterface | None = None,
        status_channel: str = STATUS_CHANNEL,
        command_channel: str = COMMAND_CHANNEL,
        timeout: float | None = None,
        controller_mode: ControllerMode = ControllerMode.TRANSPARENT
) -> Diagram:
    """The controller Diagram running the real exo over LCM.

    ``controller`` must have the input ports ``SENSOR_PORTS`` and the
    outputs ``motor_torque`` and ``fault`` (its other outputs, the
    diagnostics, are exported unchanged). ``lcm`` (e.g. a shared
    ``DrakeLcm("memq://")`` in tests) takes precedence over ``lcm_url``.
    Exported outputs: every controller output, every SENSOR_PORTS and
    STATUS_PORTS name, and ``lcm_command`` (the message being published).
    """
    missing = [n for n in SENSOR_PORTS if not controller.HasInputPort(n)]
    missing += [n for n in (COMMAND_PORT[0], "fault")
                if not controller.HasOutputPort(n)]
    if missing:
        raise ValueError(
            f"controller: Diagram {controller.get_name()!r} lacks the ports "
            f"{missing} of the exo_drake.ports contract")
    if lcm is None:
        lcm = DrakeLcm(lcm_url)
    builder = DiagramBuilder()
    ports = make_hardware_interface(
        builder, params, lcm=lcm, status_channel=status_channel,
        command_channel=command_channel, timeout=timeout,
        controller_mode=controller_mode)
    ctrl = builder.AddSystem(controller)
    for name in SENSOR_PORTS:
        builder.Connect(ports[name], ctrl.GetInputPort(name))
    builder.Connect(ctrl.GetOutputPort(COMMAND_PORT[0]), ports[COMMAND_PORT[0]])
    builder.Connect(ctrl.GetOutputPort("fault"), ports["controller_fault"])
    exported = set()
    for i in range(ctrl.num_output_ports()):
        port = ctrl.get_output_port(i)
        builder.ExportOutput(port, port.get_name())
        exported.add(port.get_name())
    for name, port in ports.items():
        if name in (COMMAND_PORT[0], "controller_fault") or name in exported:
            continue
        builder.ExportOutput(port, name)
    diagram = builder.Build()
    diagram.set_name("exo_hardware")
    return diagram
