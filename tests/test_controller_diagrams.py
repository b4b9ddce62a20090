"""The controller Diagrams (WECC fused and multi-system, simplified): the
port contract, periodic at 333 Hz, finite torques within limits for the
same inputs, safe on NaN sensors; the exported graphs."""

import argparse

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from exo_drake.cli import diagrams as diagrams_cmd
from exo_drake.reference.virtual_mass_qp import RebuiltSolver
from exo_drake.control.factory import (ControllerConfig,
                                       make_simplified_controller,
                                       make_wecc_controller)
from exo_drake.ports import (COMMAND_PORT, DIAGNOSTIC_PORTS,
                             HELD_FEEDTHROUGH_PORT, SENSOR_PORTS, Fault,
                             GaitState)

# Standing in double stance: a slightly flexed posture, the person's and the
# exo's weight shared 55/45 by the feet (force plates measure both).
STANDING = {
    "joint_position": [0.1, -0.15, 0.05, -0.1],
    "joint_velocity": [0.05, -0.02, 0.0, 0.01],
    "joint_torque_measured": [4.0, -2.0, 3.0, 1.0],
    "backpack_pitch": [0.02],
    "backpack_rate": [0.0],
    "grf_left": [10.0, 495.0],
    "grf_right": [-10.0, 405.0],
}


@pytest.fixture(scope="module")
def diagrams(params, wbd):
    return {"wecc": make_wecc_controller(params, dynamics=wbd),
            "wecc_diagram": make_wecc_controller(
                params, ControllerConfig(form="diagram"), dynamics=wbd),
            "simplified": make_simplified_controller(params),
            "simplified_diagram": make_simplified_controller(
                params, ControllerConfig(kind="simplified", form="diagram"))}


def ports(system, kind):
    n = system.num_input_ports() if kind == "in" else system.num_output_ports()
    get = system.get_input_port if kind == "in" else system.get_output_port
    return {get(i).get_name(): get(i).size() for i in range(n)}


def run_ticks(diagram, params, inputs, n):
    ctx = diagram.CreateDefaultContext()
    for name, val in inputs.items():
        diagram.GetInputPort(name).FixValue(ctx, np.asarray(val, dtype=float))
    for k in range(n):
        ctx.SetTime(k * params.control_period)
        ctx.SetDiscreteState(diagram.EvalUniquePeriodicDiscreteUpdate(ctx))
    return ctx, {name: diagram.GetOutputPort(name).Eval(ctx).copy()
                 for name in ports(diagram, "out")}


@pytest.mark.parametrize("name", ["wecc", "wecc_diagram", "simplified",
                                  "simplified_diagram"])
def test_port_contract(diagrams, name):
    d = diagrams[name]
    assert ports(d, "in") == SENSOR_PORTS
    want = dict(DIAGNOSTIC_PORTS)
    want[COMMAND_PORT[0]] = COMMAND_PORT[1]
    if not name.endswith("_diagram"):   # the fused forms' held feedthrough
        want[HELD_FEEDTHROUGH_PORT[0]] = HELD_FEEDTHROUGH_PORT[1]
    assert ports(d, "out") == want


@pytest.mark.parametrize("name", ["wecc", "simplified"])
def test_the_held_feedthrough_is_the_last_ticks(diagrams, params, name):
    # After the update at t_k the held copy is [tau_int_estimate, fault] as
    # the feedthrough ports gave them at t_k, before the update (a walk:
    # the stream's changing sensor values, a NaN velocity at tick 6).
    d = diagrams[name]
    ctx = d.CreateDefaultContext()
    held = d.GetOutputPort(HELD_FEEDTHROUGH_PORT[0])
    for k in range(12):
        vals = dict(STANDING)
        vals["joint_position"] = np.asarray(STANDING["joint_position"],
                                            float) + 0.02 * k
        vals["joint_velocity"] = np.full(4, np.nan if k == 6 else 0.1 * k)
        for port, val in vals.items():
            d.GetInputPort(port).FixValue(ctx, np.asarray(val, dtype=float))
        ctx.SetTime(k * params.control_period)
        before = np.r_[d.GetOutputPort("tau_int_estimate").Eval(ctx),
                       d.GetOutputPort("fault").Eval(ctx)]
        ctx.SetDiscreteState(d.EvalUniquePeriodicDiscreteUpdate(ctx))
        np.testing.assert_array_equal(held.Eval(ctx), before)
        if k == 6:
            assert before[5] > 0   # the fault bit of the NaN velocity


@pytest.mark.parametrize("name", ["wecc", "wecc_diagram", "simplified"])
def test_periodic_at_control_period(diagrams, params, name):
    attr = diagrams[name].GetUniquePeriodicDiscreteUpdateAttribute()
    assert attr is not None
    assert attr.period_sec() == pytest.approx(0.003)  # 333 Hz
    assert attr.offset_sec() == 0.0


@pytest.mark.parametrize("name", ["wecc", "wecc_diagram", "simplified"])
def test_standing_gives_finite_torques_within_limits(diagrams, params, name):
    _, out = run_ticks(diagrams[name], params, STANDING, 5)
    for val in out.values():
        assert np.isfinite(val).all()
    tau = out["motor_torque"]
    assert (np.abs(tau) <= 80.0).all() and np.abs(tau).max() > 0.1
    assert GaitState(int(out["gait_state"][0])) == GaitState.DOUBLE_STANCE
    assert out["alpha"][0] == pytest.approx(495.0 / 900.0)  # eq. 8
    assert out["gamma"][0] == pytest.approx(10.0 / 495.0)   # eq. 18
    assert out["fault"][0] == 0.0
    if name == "simplified":
        assert out["tau_int_estimate"][0] == 0.0  # no backpack in eq. 20
    else:  # WECC estimates the backpack row too (the user carries it)
        assert abs(out["tau_int_estimate"][0]) > 1.0


def test_fast_and_rebuilt_qp_diagrams_agree(params, wbd):
    fast = make_wecc_controller(params, dynamics=wbd)
    rebuilt = make_wecc_controller(params, dynamics=wbd,
                                   solver=RebuiltSolver())
    _, a = run_ticks(fast, params, STANDING, 4)
    _, b = run_ticks(rebuilt, params, STANDING, 4)
    np.testing.assert_allclose(a["motor_torque"], b["motor_torque"],
                               atol=1e-5)
    np.testing.assert_allclose(a["qdd_command"], b["qdd_command"], atol=1e-5)


@pytest.mark.parametrize("name", ["wecc", "wecc_diagram", "simplified"])
def test_nan_sensor_gives_zero_torque_and_fault(diagrams, params, name):
    bad = dict(STANDING, joint_velocity=[0.0, np.nan, 0.0, 0.0])
    _, out = run_ticks(diagrams[name], params, bad, 3)
    np.testing.assert_array_equal(out["motor_torque"], np.zeros(4))
    assert int(out["fault"][0]) & Fault.SENSOR_INVALID
    for val in out.values():
        assert np.isfinite(val).all()


def test_haptic_mode_simulates(params, wbd):
    d = make_wecc_controller(params, ControllerConfig(
        mode="haptic", use_horizontal_grf=False), dynamics=wbd)
    ctx = d.CreateDefaultContext()
    for name, val in STANDING.items():
        d.GetInputPort(name).FixValue(ctx, np.asarray(val, dtype=float))
    sim = Simulator(d, ctx)
    sim.AdvanceTo(0.05)
    assert d.GetOutputPort("gamma").Eval(ctx)[0] == 0.0  # FSR mode
    tau_des = d.GetOutputPort("tau_int_desired").Eval(ctx)
    assert np.abs(tau_des).max() > 0.1  # eq. 28 spring toward q*
    assert (np.abs(d.GetOutputPort("motor_torque").Eval(ctx)) <= 80).all()


def test_diagrams_command_writes_dot(tmp_path, monkeypatch):
    monkeypatch.setattr(diagrams_cmd.shutil, "which", lambda _: None)
    args = argparse.Namespace(out=tmp_path, params=None, max_depth=1,
                              only=None, no_svg=False)
    assert diagrams_cmd.run(args) == 0
    for name in ("wecc_controller", "wecc_controller_reference",
                 "simplified_controller", "simplified_controller_reference"):
        text = (tmp_path / f"{name}.dot").read_text()
        assert text.startswith("digraph") and "motor_torque" in text
        assert not (tmp_path / f"{name}.svg").exists()  # no `dot` binary
    # The exported WECC is the form that runs; the multi-system Diagram is
    # exported as the reference structure.
    running = (tmp_path / "wecc_controller.ports.dot").read_text()
    reference = (tmp_path / "wecc_controller_reference.ports.dot").read_text()
    assert "name=wecc_tick" in running and "stance_dynamics" not in running
    assert "name=stance_dynamics" in reference and "wecc_tick" not in reference
    running = (tmp_path / "simplified_controller.ports.dot").read_text()
    reference = (tmp_path /
                 "simplified_controller_reference.ports.dot").read_text()
    assert ("name=simplified_tick" in running
            and "haptic_reference" not in running)
    assert ("name=simplified_controller" in reference
            and "simplified_tick" not in reference)
    # The top level: one box per subsystem, the ports in each one's graph.
    top = (tmp_path / "wecc_controller_reference.dot").read_text()
    assert "<B>stance_dynamics</B>" in top and "<TABLE" not in top
    assert "tau_int_conditioned -&gt; tau_int_estimate" in top
    subs = sorted(p.stem for p in (tmp_path / "wecc_controller_reference")
                  .glob("*.dot"))
    assert len(subs) == 10 and "virtual_mass_qp" in subs
    assert "name=virtual_mass_qp" in (tmp_path / "wecc_controller_reference"
                                      / "virtual_mass_qp.dot").read_text()
    # Deterministic: exported again after other Diagrams were built (other
    # system ids, other addresses), the same bytes, every file.
    again = tmp_path / "again"
    args.out, args.only = again, ["hardware", "wecc_controller"]
    assert diagrams_cmd.run(args) == 0
    files = sorted(p.relative_to(again) for p in again.rglob("*.dot"))
    # 2 graphs each + their subsystems (hardware: decoder, encoder,
    # controller, diagnostics sampler and encoder; WECC fused: 4, the
    # sensor Multiplexer, the tick and the Demultiplexers of its state and
    # of its feedthrough)
    assert len(files) == 2 * 2 + 5 + 4
    for f in files:
        assert (again / f).read_bytes() == (tmp_path / f).read_bytes(), f
