"""The controller's diagnostics channel: the DiagnosticsEncoder on fixed
inputs; the LCM-driven loop publishing one ``exo_diagnostics`` per command
over memq://, decoded and compared with the controller's own outputs; the
flags of `exo-drake hardware`."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.lcm import DrakeLcm

from exo_drake.hardware.auth import MessageAuth
from exo_drake.cli.main import main
from exo_drake.config.params import ParamError, load_params
from exo_drake.config.scenario import load_scenario
from exo_drake.hardware.diagnostics import DIAGNOSTIC_INPUTS, DiagnosticsEncoder
from exo_drake.hardware.driven_loop import ControllerLoop
from exo_drake.hardware.encoder import ControllerMode, off_command
from exo_drake.hardware.interface import make_hardware_diagram
from exo_drake.hardware.lcmtypes import exo_command, exo_diagnostics
from exo_drake.ports import Fault, GaitState
from exo_drake.runs.lockstep import Lockstep, scenario_controller

INPUTS = {
    "tau_int_estimate": [0.5, -1.25, 2.0, 3.5, -4.75],
    "tau_int_desired": [0.0, 0.1, -0.2, 0.3, -0.4],
    "qdd_command": [1.0, -2.0, 3.0, -4.0, 5.0],
    "gait_state": [float(GaitState.DOUBLE_STANCE)],
    "alpha": [0.375],
    "gamma": [0.625],
    "fault": [float(Fault.QP_FAILED | Fault.GRF_INVALID)],
}


def _command() -> exo_command:
    c = exo_command()
    c.utime, c.status_sequence, c.num_joints = 36_000, 12, 4
    c.motor_torque = [10.0, -20.0, 30.0, -40.0]
    c.enable, c.controller_mode = True, int(ControllerMode.SAFE)
    c.fault_bits = int(Fault.QP_FAILED | Fault.GRF_INVALID
                       | Fault.COMMAND_CLIPPED)
    return c


def _encode(inputs=INPUTS, command=None) -> exo_diagnostics:
    dut = DiagnosticsEncoder()
    ctx = dut.CreateDefaultContext()
    for name, v in inputs.items():
        dut.GetInputPort(name).FixValue(ctx, np.asarray(v, float))
    dut.GetInputPort("lcm_command").FixValue(ctx, command or _command())
    msg = dut.GetOutputPort("lcm_diagnostics").Eval(ctx)
    # what goes on the bus decodes to the same message
    return exo_diagnostics.decode(msg.encode())


def test_ports_are_the_controllers_diagnostics():
    assert DIAGNOSTIC_INPUTS == {
        "tau_int_estimate": 5, "tau_int_desired": 5, "qdd_command": 5,
        "gait_state": 1, "alpha": 1, "gamma": 1, "fault": 1}


def test_copies_the_controller_outputs_and_the_command():
    m = _encode()
    assert (m.utime, m.status_sequence) == (36_000, 12)   # the command's
    assert (m.num_joints, m.num_coordinates) == (4, 5)
    assert list(m.tau_int_estimate) == [0.5, -1.25, 2.0, 3.5, -4.75]
    assert list(m.tau_int_desired) == [0.0, 0.1, -0.2, 0.3, -0.4]
    assert list(m.qdd_command) == [1.0, -2.0, 3.0, -4.0, 5.0]
    assert list(m.motor_torque) == [10.0, -20.0, 30.0, -40.0]
    assert m.gait_state == 3 and (m.alpha, m.gamma) == (0.375, 0.625)
    assert m.qp_failed is True                    # QP_FAILED (4) in fault
    assert m.controller_fault_bits == 5           # QP_FAILED | GRF_INVALID
    assert m.fault_bits == 69                     # + COMMAND_CLIPPED (64)
    assert m.controller_mode == ControllerMode.SAFE


def test_no_qp_failure_and_a_disabled_command():
    cmd = off_command(utime=3_000, status_sequence=1,
                      fault_bits=int(Fault.DISABLED))
    m = _encode({**INPUTS, "fault": [0.0], "gait_state": [0.0]}, cmd)
    assert m.qp_failed is False and m.controller_fault_bits == 0
    assert list(m.motor_torque) == [0.0] * 4 and m.fault_bits == 32
    assert m.controller_mode == ControllerMode.OFF and m.gait_state == 0


@pytest.mark.parametrize("gait,fault", [(math.nan, 0.5), (-1.0, -4.0),
                                        (2.5, math.inf), (200.0, 2.0 ** 31)])
def test_unreadable_codes_are_minus_one(gait, fault):
    m = _encode({**INPUTS, "gait_state": [gait], "fault": [fault],
                 "alpha": [math.nan]})
    assert m.gait_state == -1 and m.controller_fault_bits == -1
    assert m.qp_failed is False
    assert math.isnan(m.alpha)        # floats as the controller made them


def test_loop_refuses_a_diagnostics_channel_it_cannot_serve():
    params = load_params()
    scenario = load_scenario(None, [])
    d = make_hardware_diagram(params,
                              controller=scenario_controller(scenario, params))
    lcm = DrakeLcm("memq://")
    with pytest.raises(ParamError, match="diagnostics_channel"):
        ControllerLoop(d, params, lcm=lcm, auth=MessageAuth.insecure(),
                       diagnostics_channel="EXO_COMMAND")
    with pytest.raises(ParamError, match="diagnostics_channel"):
        ControllerLoop(d, params, lcm=lcm, auth=MessageAuth.insecure(),
                       diagnostics_channel="")


@pytest.mark.parametrize("argv,flag", [
    (["--diagnostics-channel", "A B"], "--diagnostics-channel"),
    (["--diagnostics-channel", "EXO_STATUS"], "--diagnostics-channel"),
])
def test_hardware_flags(argv, flag):
    with pytest.raises(SystemExit) as e:
        main(["hardware", "--duration", "0.01", *argv])
    assert flag in str(e.value) and "\n" not in str(e.value)


def test_hardware_says_where_it_publishes(capsys):
    assert main(["hardware", "--duration", "0.01", "--insecure"]) == 0
    assert "diagnostics EXO_DIAGNOSTICS" in capsys.readouterr().out
    assert main(["hardware", "--duration", "0.01", "--insecure",
                 "--no-diagnostics"]) == 0
    assert "diagnostics" not in capsys.readouterr().out.split("\n")[0]


@pytest.mark.slow
def test_published_diagnostics_are_the_controllers_outputs():
    """1.5 s of WECC walking in lockstep over memq://, the dead-man
    released for the last 0.3 s: every command has exactly one
    diagnostics message (same utime and status), whose fields are the
    controller's outputs at that tick bit for bit (the same doubles are
    copied, LCM encodes IEEE doubles exactly) and whose torque, mode and
    fault bits are the command's."""
    scenario = load_scenario(None, ["duration=1.5"])
    ls = Lockstep(scenario, diagnostics_channel="EXO_DIAGNOSTICS")
    diags: list[exo_diagnostics] = []
    cmds: list[exo_command] = []
    ls.lcm.Subscribe("EXO_DIAGNOSTICS",
                     lambda d: diags.append(exo_diagnostics.decode(d)))
    ls.lcm.Subscribe("EXO_COMMAND", lambda d: cmds.append(exo_command.decode(d)))
    for k in range(500):
        if k == 400:
            ls.set_dead_man(False)
        ls.step()
    ls.finish()
    assert len(diags) == len(cmds) == len(ls.rows) == 501   # ticks 0..500
    h_us = ls.period * 1e6
    for c, m in zip(cmds, diags):
        k = int(round(m.utime / h_us))
        row = ls.rows[k]
        assert (m.utime, m.status_sequence) == (c.utime, c.status_sequence)
        assert m.status_sequence == k            # status k answered at tick k
        for name in ("tau_int_estimate", "tau_int_desired", "qdd_command"):
            assert list(getattr(m, name)) == list(row[name]), (k, name)
        assert m.gait_state == row["gait_state"][0]
        assert (m.alpha, m.gamma) == (row["alpha"][0], row["gamma"][0])
        assert m.controller_fault_bits == row["fault"][0]
        assert m.qp_failed == bool(int(row["fault"][0]) & Fault.QP_FAILED)
        assert list(m.motor_torque) == list(c.motor_torque)
        assert (m.controller_mode, m.fault_bits) == (c.controller_mode,
                                                     c.fault_bits)
    # not a trivial run: walking (the three stance states), real estimates
    # and torques, then the dead-man's zero commands
    assert {m.gait_state for m in diags} >= {1, 2, 3}
    assert max(abs(x) for m in diags for x in m.tau_int_estimate) > 1.0
    assert max(abs(x) for m in diags[:400] for x in m.motor_torque) > 10.0
    released = diags[-60:]             # the decoder needs ~a tick to see it
    assert all(m.fault_bits & Fault.DISABLED for m in released)
    assert all(list(m.motor_torque) == [0.0] * 4 for m in released)
    assert all(m.controller_mode == ControllerMode.OFF for m in released)
