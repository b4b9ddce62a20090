"""SimplifiedTick (make_simplified_controller(form="fused")): the whole
simplified tick in one LeafSystem, the blocks' compiled step functions in the
Diagram's order, gives the multi-system Diagram's outputs, tick by tick, over
a recorded walking stream with faults; and its double pendulums are Drake's
(the kernel against SimplifiedDynamics' plants)."""

import numba
import numpy as np
import pytest

from exo_drake.runs.bench import DiagramTicker, SensorStream, walking_stream
from exo_drake.control.factory import (ControllerConfig, make_controller,
                                       make_simplified_controller,
                                       make_wecc_controller)
from exo_drake.control.blocks.simplified import SIMPLIFIED_T
from exo_drake.dynamics.jit_numba import to_numba
from exo_drake.control.fused.simplified import (SIMPLIFIED_TICK_T,
                                                SimplifiedTickConfig)
from exo_drake.dynamics.simplified import (LEG_MODELS_T, SimplifiedDynamics,
                                           leg_dynamics)
from exo_drake.ports import (COMMAND_PORT, DIAGNOSTIC_PORTS,
                             HELD_FEEDTHROUGH_PORT, SENSOR_PORTS, Fault,
                             GaitState)


@pytest.fixture(scope="module")
def stream(params):
    """2.1 s of walking (a 60 Nm push at t < 0.15 s and a fast segment at
    1.0-1.3 s make the torque and power limits bite) with injected faults
    and a flight."""
    s = walking_stream(params, 700)
    d = {k: v.copy() for k, v in s.data.items()}
    d["joint_velocity"][100, 1] = np.nan          # sensor NaN
    d["grf_left"][150, 1] = np.nan                # GRF NaN: held
    d["grf_right"][151, 1] = -50.0                # negative vertical GRF
    d["joint_torque_measured"][200, 2] = np.inf   # that leg's estimate held
    d["backpack_pitch"][250, 0] = np.nan
    d["grf_left"][400:470] = 0.0                  # 210 ms off the ground
    d["grf_right"][400:470] = 0.0
    return SensorStream(s.t, d)


def run_side_by_side(params, stream, n=None, **kw):
    """Both Diagrams over the stream; returns what was seen (gait states,
    fault bits)."""
    multi = DiagramTicker(make_simplified_controller(
        params, ControllerConfig(kind="simplified", form="diagram", **kw)),
        period=params.control_period)
    fused = DiagramTicker(make_simplified_controller(
        params, ControllerConfig(kind="simplified", form="fused", **kw)),
        period=params.control_period)
    seen = {"states": set(), "faults": 0}
    feedthrough = [fused.diagram.GetOutputPort(p)
                   for p in ("tau_int_estimate", "fault")]
    for k in range(n or stream.n):
        r = stream.tick(k)
        multi(r)
        fused.load(r)
        before = np.concatenate([p.Eval(fused.context) for p in feedthrough])
        fused.step()
        a, b = multi.outputs(), fused.outputs()
        # the fused form's held feedthrough (the multi-system Diagram has
        # none), which the update kernel computes on its way: the
        # feedthrough kernel's value before the update, bit for bit
        np.testing.assert_array_equal(b.pop(HELD_FEEDTHROUGH_PORT[0]), before,
                                      err_msg=f"tick {k}, held feedthrough")
        assert a.keys() == b.keys()
        for name in a:
            # The same compiled functions in the same order: bit for bit.
            np.testing.assert_array_equal(b[name], a[name],
                                          err_msg=f"tick {k}, port {name}")
        seen["states"].add(GaitState(int(b["gait_state"][0])))
        seen["faults"] |= int(b["fault"][0])
    return seen


def test_fused_equals_multi_system_over_walking_with_faults(params, stream):
    seen = run_side_by_side(params, stream)
    # Every gait state, both kinds of bad sensor data and the clip.
    assert seen["states"] == set(GaitState)
    for bit in (Fault.GRF_INVALID, Fault.SENSOR_INVALID,
                Fault.COMMAND_CLIPPED):
        assert seen["faults"] & bit


@pytest.mark.parametrize("kw", [
    {"mode": "haptic", "use_horizontal_grf": False},
    {"mode": "haptic", "haptic_filter_order": 2},
    {"include_rotor_inertia": False}])
def test_fused_other_configurations(params, stream, kw):
    # Haptic rendering (eq. 28) with insole GRFs, the second-order filter,
    # no rotor inertia in the forward model: still the Diagram's outputs.
    run_side_by_side(params, stream, n=300, **kw)


def test_fused_is_what_the_config_builds(params):
    # ControllerConfig's default form is "fused" for either kind; the
    # contract's ports, one periodic update at 333 Hz.
    d = make_controller(ControllerConfig(kind="simplified"), params)
    assert d.HasSubsystemNamed("simplified_tick")
    ins = {d.get_input_port(i).get_name(): d.get_input_port(i).size()
           for i in range(d.num_input_ports())}
    outs = {d.get_output_port(i).get_name(): d.get_output_port(i).size()
            for i in range(d.num_output_ports())}
    assert ins == SENSOR_PORTS
    assert outs == {**DIAGNOSTIC_PORTS, COMMAND_PORT[0]: COMMAND_PORT[1],
                    HELD_FEEDTHROUGH_PORT[0]: HELD_FEEDTHROUGH_PORT[1]}
    attr = d.GetUniquePeriodicDiscreteUpdateAttribute()
    assert attr.period_sec() == pytest.approx(0.003) and attr.offset_sec() == 0


def test_leg_kernel_equals_drake_pendulums(params):
    # The compiled double pendulums against the Drake plants they replace:
    # M (symmetric, positive definite), b and g at 100 random states of
    # either model, to rounding (|x| up to ~20, so 1e-12 is ~1e-13 relative).
    simp = SimplifiedDynamics(params)
    rng = np.random.default_rng(3)
    for _ in range(100):
        q, v = rng.uniform(-1.5, 1.5, 2), rng.uniform(-6.0, 6.0, 2)
        theta0 = float(rng.uniform(-0.4, 0.4))
        for stance in (True, False):
            ref = (simp.stance if stance else simp.swing)(q, v, theta0)
            M, b, g = leg_dynamics(simp.models, stance, q, v, theta0)
            np.testing.assert_allclose(M, ref.M, rtol=0, atol=1e-12)
            np.testing.assert_allclose(b, ref.b, rtol=0, atol=1e-12)
            np.testing.assert_allclose(g, ref.g, rtol=0, atol=1e-12)
            assert np.array_equal(M, M.T)
            assert np.all(np.linalg.eigvalsh(M) > 0)


def test_configs_are_the_struct_types_the_kernels_take(params):
    # The tick's kernels are called without numba's type dispatch: the
    # configs made from the parameters must be exactly the declared types.
    cfg = SimplifiedTickConfig.from_params(params, ControllerConfig(
        kind="simplified", mode="haptic", haptic_filter_order=2))
    assert numba.typeof(cfg) == to_numba(SIMPLIFIED_TICK_T)
    assert numba.typeof(cfg.control) == to_numba(SIMPLIFIED_T)
    assert numba.typeof(cfg.control.legs) == to_numba(LEG_MODELS_T)


@pytest.mark.parametrize("make", [make_simplified_controller,
                                  make_wecc_controller])
def test_an_unknown_form_is_a_one_line_error(params, make):
    with pytest.raises(ValueError) as e:   # a config built in code
        make(params, ControllerConfig(form="multi"))
    assert str(e.value) == ("form: must be one of fused, diagram; "
                            "got 'multi'")
