"""The one controller factory: ControllerConfig (YAML, validation), what
make_controller builds for each kind / form / option, the scenario's config,
the CLI flag that selects the form, and the blocks' configuration structs."""

import sys

import numba
import numpy as np
import pytest
from pydrake.systems.framework import Diagram

from exo_drake.cli.main import build_parser
from exo_drake.cli.resolve import resolve_scenario
from exo_drake.cli import hardware as hardware_cmd
from exo_drake.control.blocks import (acceleration, estimate_conditioning,
                                      estimator, friction, gait_state_machine,
                                      haptic_reference, qp_problem)
from exo_drake.control.fused import wecc as wecc_tick
from exo_drake.dynamics.jit_numba import to_numba
from exo_drake.control.factory import (ControllerConfig, ControllerConfigError,
                                       EstimatorOptions,
                                       load_controller_config, make_controller)
from exo_drake.runs.simulation import build_simulation, controller_config
from exo_drake.config import scenario as scenario_module
from exo_drake.config.scenario import load_scenario

STANDING = {
    "joint_position": [0.1, -0.15, 0.05, -0.1],
    "joint_velocity": [0.05, -0.02, 0.0, 0.01],
    "joint_torque_measured": [4.0, -2.0, 3.0, 1.0],
    "backpack_pitch": [0.02],
    "backpack_rate": [0.0],
    "grf_left": [10.0, 495.0],
    "grf_right": [-10.0, 405.0],
}


def names(diagram: Diagram) -> set:
    """The names of all systems in ``diagram``, nested Diagrams included."""
    out = set()
    for s in diagram.GetSystems():
        out.add(s.get_name())
        if isinstance(s, Diagram):
            out |= names(s)
    return out


def ticks(diagram, params, n=3):
    ctx = diagram.CreateDefaultContext()
    for name, val in STANDING.items():
        diagram.GetInputPort(name).FixValue(ctx, np.asarray(val, float))
    for k in range(n):
        ctx.SetTime(k * params.control_period)
        ctx.SetDiscreteState(diagram.EvalUniquePeriodicDiscreteUpdate(ctx))
    return {p: diagram.GetOutputPort(p).Eval(ctx).copy()
            for p in ("motor_torque", "tau_int_estimate", "qdd_command")}


def test_yaml_round_trip_and_defaults():
    cfg = load_controller_config("""
kind: wecc
mode: haptic
form: diagram
observer: false
use_horizontal_grf: false
solver: drake
haptic_filter_order: 2
estimator:
  method: eq19
  inertia: measured
  acceleration_cutoff_hz: 8.0
""")
    assert cfg == ControllerConfig(
        mode="haptic", form="diagram", use_horizontal_grf=False,
        solver="drake", haptic_filter_order=2,
        estimator=EstimatorOptions(method="eq19", inertia="measured",
                                   acceleration_cutoff_hz=8.0))
    # The paper's controller by default: WECC, transparency, eq. 15 without
    # the inertial term, the fused form.
    d = load_controller_config("{}")
    assert (d.kind, d.mode, d.form, d.estimator.inertia) == (
        "wecc", "transparent", "fused", "none")


@pytest.mark.parametrize("text, message", [
    ("kind: pid", "kind: must be one of ['wecc', 'simplified'], got 'pid'"),
    ("form: multi", "form: must be one of ['fused', 'diagram']"),
    ("{kind: simplified, solver: drake}",
     "estimator, solver: options of the WECC controller"),
    ("solver: rebuilt", "solver: must be one of ['osqp', 'drake']"),
    ("haptic_filter_order: 3", "haptic_filter_order: must be one of [1, 2]"),
    ("estimator: {inertia: acceleration}",
     "estimator.inertia: must be one of ['none', 'commanded', 'measured']"),
    ("estimator: {method: pinv}", "estimator.method: must be one of"),
    ("estimator: {acceleration_cutoff_hz: 500.0}",
     "estimator.acceleration_cutoff_hz: must be in (0, 166.667) Hz"),
    ("{kind: simplified, form: diagram, estimator: {inertia: measured}}",
     "estimator, solver: options of the WECC controller"),
    ("colour: red", "colour"),
])
def test_bad_config_is_one_line_naming_the_field(text, message):
    with pytest.raises(ControllerConfigError) as e:
        load_controller_config(text)
    assert message in str(e.value) and "\n" not in str(e.value)


@pytest.mark.parametrize("config, has, lacks", [
    (ControllerConfig(), {"wecc_tick", "sensor_mux", "state_demux"},
     {"stance_dynamics"}),
    (ControllerConfig(form="diagram"),
     {"stance_dynamics", "estimator", "virtual_mass_qp", "fault_or"},
     {"wecc_tick", "acceleration_estimate"}),
    (ControllerConfig(form="diagram",
                      estimator=EstimatorOptions(inertia="measured")),
     {"acceleration_estimate", "estimator"}, {"wecc_tick"}),
    (ControllerConfig(kind="simplified", form="diagram"),
     {"simplified_controller", "haptic_reference"}, {"wecc_tick"}),
    (ControllerConfig(kind="simplified"),
     {"simplified_tick", "sensor_mux", "state_demux"},
     {"simplified_controller", "haptic_reference"}),
])
def test_make_controller_builds_what_the_config_says(params, wbd, config,
                                                     has, lacks):
    d = make_controller(config, params, dynamics=wbd)
    assert has <= names(d) and not (lacks & names(d))


def test_observer_commands_zero_and_still_estimates(params, wbd):
    on = ticks(make_controller(ControllerConfig(), params, dynamics=wbd),
               params)
    off = ticks(make_controller(ControllerConfig(observer=True), params,
                                dynamics=wbd), params)
    np.testing.assert_array_equal(off["motor_torque"], np.zeros(4))
    assert np.abs(on["motor_torque"]).max() > 0.1
    np.testing.assert_array_equal(off["tau_int_estimate"],
                                  on["tau_int_estimate"])


def test_the_inertial_term_changes_the_estimate(params, wbd):
    # Standing still (q̇ constant): the measured q̈ is 0, so "measured"
    # equals the paper's estimator; the QP's commanded q̈ is not 0, so
    # "commanded" differs by M q̈.
    out = {i: ticks(make_controller(
        ControllerConfig(estimator=EstimatorOptions(inertia=i)), params,
        dynamics=wbd), params, n=4)["tau_int_estimate"]
        for i in ("none", "commanded", "measured")}
    np.testing.assert_allclose(out["measured"], out["none"], atol=1e-12)
    assert np.abs(out["commanded"] - out["none"]).max() > 1e-3


@pytest.mark.parametrize("overrides, want", [
    ([], dict(kind="wecc", form="fused", observer=False,
              use_horizontal_grf=True)),
    (["controller=none"], dict(kind="wecc", observer=True)),
    (["drive=no-drive"], dict(kind="wecc", observer=True)),
    (["controller=simplified"], dict(kind="simplified", form="fused")),
    (["sensors.grf_mode=insole", "mode=haptic"],
     dict(use_horizontal_grf=False, mode="haptic")),
])
def test_scenario_controller_config(overrides, want):
    cfg = controller_config(load_scenario(None, overrides))
    assert {k: getattr(cfg, k) for k in want} == want
    cfg.validate()


def test_hardware_command_honours_the_controller_form(params):
    def built(*flags):
        args = build_parser().parse_args(["hardware", *flags])
        return names(hardware_cmd.build(args, resolve_scenario(args), params))
    fused = built()
    assert "wecc_tick" in fused and "stance_dynamics" not in fused
    for flags in (["--controller-form", "diagram"],
                  ["--set", "controller.form=diagram"]):
        diagram = built(*flags)
        assert "stance_dynamics" in diagram and "wecc_tick" not in diagram


@pytest.mark.parametrize("command", ["simulate", "hardware", "sim-hardware",
                                     "replay"])
def test_one_flag_name_for_the_controller_form(command):
    """Every command that builds a controller takes ``--controller-form``,
    the ``controller.form`` override."""
    argv = [command, *(["x.lcmlog"] if command == "replay" else []),
            "--controller-form", "diagram"]
    args = build_parser().parse_args(argv)
    assert resolve_scenario(args).controller.form == "diagram"


def test_block_configs_are_the_struct_types_the_kernels_take(params, wbd):
    # The per-tick kernels are called without numba's type dispatch, so the
    # configs made from the parameters must be exactly the declared types.
    cfg = wecc_tick.WeccConfig.from_params(
        params, ControllerConfig(mode="haptic", estimator=EstimatorOptions(
            inertia="measured")), dynamics=wbd)
    assert numba.typeof(cfg) == to_numba(wecc_tick.WECC_T)
    for value, declared in (
            (cfg.gait, gait_state_machine.GAIT_T),
            (cfg.acceleration, acceleration.ACCEL_T),
            (cfg.estimator, estimator.ESTIMATOR_T),
            (cfg.conditioning, estimate_conditioning.CONDITIONING_T),
            (cfg.friction, friction.FRICTION_T),
            (cfg.qp, qp_problem.QP_T),
            (cfg.haptic, haptic_reference.HAPTIC_T)):
        assert numba.typeof(value) == to_numba(declared), type(value).__name__


def _calls_of(code, fn) -> int:
    """How many times the function of ``code`` is entered while ``fn``
    runs (a profile hook: the control/ blocks import ``validate`` by
    name, so patching the module would not see their calls)."""
    n = 0

    def hook(frame, event, arg):
        nonlocal n
        if event == "call" and frame.f_code is code:
            n += 1
    sys.setprofile(hook)
    try:
        fn()
    finally:
        sys.setprofile(None)
    return n


def test_a_simulation_validates_the_scenario_once(monkeypatch):
    calls = []
    real = scenario_module.validate_scenario
    monkeypatch.setattr(scenario_module, "validate_scenario",
                        lambda s, **kw: calls.append(1) or real(s, **kw))
    s = load_scenario(None, ["duration=0.01"])
    assert len(calls) == 1
    # the station and the controller trust the loaded scenario (the
    # station checks only the plant step against the control period)
    n = _calls_of(real.__code__, lambda: build_simulation(s))
    assert n == 0 and len(calls) == 1
