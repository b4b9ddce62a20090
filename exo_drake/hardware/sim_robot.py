"""The simulated exo over LCM: the station Diagram + a robot-side bridge.

``exo-drake sim-hardware`` runs it in place of the X2 and its bridge, so the
unchanged controller Diagram cannot tell the difference::

    station SENSOR_PORTS -> RobotStatusEncoder -> lcm_status (output)
    lcm_command (input, a CommandInbox) -> RobotCommandGate -> station motor_torque

It does no LCM I/O (:class:`~exo_drake.hardware.robot_loop.RobotLoop`
publishes the status signed with the gate's key, ``SimRobot.auth``, and
fills the inbox). Exported: inputs ``lcm_command``, ``dead_man``,
``e_stop`` (optional); every station output under its name, the gate's
``bridge_motor_torque``, ``bridge_fault``, ``bridge_enabled``,
``bridge_shut_down``, and ``lcm_status``. ``latch_offset`` (2 % of the
period, 60 us) must be shorter than the plant time step. In full:
docs/architecture.md, "The simulated exo over LCM".
"""

from __future__ import annotations

import dataclasses as dc
from typing import Any

from pydrake.systems.framework import DiagramBuilder

from exo_drake.hardware.auth import MessageAuth
from exo_drake.hardware.robot_safety import RobotCommandGate
from exo_drake.hardware.robot_status import RobotStatusEncoder
from exo_drake.config.params import ExoParams, ParamError
from exo_drake.ports import COMMAND_PORT, LOAD_CELL_PORTS, SENSOR_PORTS
from exo_drake.config.scenario import Scenario
from exo_drake.station import Station, make_station

SIM_ROBOT_NAME = "sim_robot"
LATCH_OFFSET_FRACTION = 0.02  # of the control period


@dc.dataclass
class SimRobot:
    """The simulated exo over LCM and handles to its parts."""

    diagram: Any
    station: Station
    gate: RobotCommandGate
    status_encoder: RobotStatusEncoder
    params: ExoParams          # the subject-fitted parameters (station.params)
    latch_offset: float        # s after each tick at which the gate latches

    @property
    def auth(self) -> MessageAuth | None:
        """The gate's key (``None``: no key, the gate never enables)."""
        return self.gate.auth

    @property
    def robot_session(self) -> int:
        return self.gate.robot_session

    def set_initial_state(self, root_context, t: float = 0.0) -> None:
        """The station's consistent start (before ``Initialize()``)."""
        self.station.set_initial_state(root_context, t)


def make_sim_robot_diagram(
        scenario: Scenario, params: ExoParams | None = None, *,
        auth: MessageAuth | None = None,
        robot_session: int | None = None,
        timeout: float | None = None,
        max_status_lag: int | None = None,
        latch_offset: float | None = None,
        robot_limits: bool = True,
        builder: DiagramBuilder | None = None) -> SimRobot:
    """Build the simulated exo over LCM (module doc).

    ``params``: exo parameters before the subject fit (as
    :func:`~exo_drake.station.make_station`). ``auth`` / ``robot_session``:
    the gate's key and session (:class:`~exo_drake.hardware.robot_safety.
    RobotCommandGate`; ``auth=None``: no key, never enabled).
    ``timeout`` / ``max_status_lag``:
    robot-side command watchdog (default 3 control periods / 3 statuses).
    ``robot_limits``: the gate's shutdowns and position limits (on by
    default, as on the X2). With ``builder`` the Diagram is also added to it. Raises
    :class:`~exo_drake.config.params.ParamError` (or ``ScenarioError``) naming a
    bad field.
    """
    b = DiagramBuilder()
    station = make_station(scenario, params, builder=b)
    p = station.params
    period = p.control_period
    if latch_offset is None:
        latch_offset = LATCH_OFFSET_FRACTION * period
    if not latch_offset < scenario.time_step:
        raise ParamError(
            f"latch_offset: must be shorter than the plant time_step "
            f"{scenario.time_step:g} s, got {latch_offset:g} s")
    sd = station.diagram
    gate = RobotCommandGate(
        p, auth=auth, robot_session=robot_session, timeout=timeout,
        max_status_lag=max_status_lag, latch_offset=latch_offset,
        limits=robot_limits)
    encoder = b.AddNamedSystem("status_encoder", RobotStatusEncoder(
        p, has_horizontal_grf=scenario.sensors.grf_mode == "force_plate",
        session=gate.robot_session))
    b.AddNamedSystem("command_gate", gate)
    for name in (*SENSOR_PORTS, *LOAD_CELL_PORTS):   # NaN cells: none
        b.Connect(sd.GetOutputPort(name), encoder.GetInputPort(name))
    for name in ("joint_position", "joint_velocity"):
        b.Connect(sd.GetOutputPort(name), gate.GetInputPort(name))
    b.Connect(gate.GetOutputPort("shut_down"), encoder.GetInputPort("shut_down"))
    b.ExportInput(gate.GetInputPort("e_stop"), "e_stop")
    b.ExportInput(gate.GetInputPort("lcm_command"), "lcm_command")
    b.Connect(gate.GetOutputPort("motor_torque"),
              sd.GetInputPort(COMMAND_PORT[0]))
    b.ExportInput(encoder.GetInputPort("dead_man"), "dead_man")
    b.ConnectInput("dead_man", gate.GetInputPort("dead_man"))
    for i in range(sd.num_output_ports()):
        port = sd.get_output_port(i)
        b.ExportOutput(port, port.get_name())
    b.ExportOutput(gate.GetOutputPort("motor_torque"), "bridge_motor_torque")
    b.ExportOutput(gate.GetOutputPort("fault"), "bridge_fault")
    b.ExportOutput(gate.GetOutputPort("enabled"), "bridge_enabled")
    b.ExportOutput(gate.GetOutputPort("shut_down"), "bridge_shut_down")
    b.ExportOutput(encoder.GetOutputPort("lcm_status"), "lcm_status")
    diagram = b.Build()
    diagram.set_name(SIM_ROBOT_NAME)
    if builder is not None:
        builder.AddSystem(diagram)
    return SimRobot(diagram, station, gate, encoder, p, float(latch_offset))
