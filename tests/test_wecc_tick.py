"""WeccTick (make_wecc_controller(fused=True)): the whole WECC tick in one
LeafSystem running a compiled kernel gives the multi-system Diagram's
outputs, tick by tick, over a recorded walking stream with faults."""

import numpy as np
import pytest

from exo_drake.benchmarking import DiagramTicker, SensorStream, walking_stream
from exo_drake.control.gait_state_machine import (GaitConfig, GaitMemory,
                                                  gait_update)
from exo_drake.control.wecc_tick import (SLICES, STATE_SIZE, _C_ABSOLUTE,
                                         _C_DEBOUNCE, _C_FABS, _C_FLIGHT,
                                         _C_GAMMA_MAX, _C_NEG_TOL, _C_RATIO,
                                         _C_USE_H, _gait_core)
from exo_drake.controllers import make_wecc_controller
from exo_drake.ports import (COMMAND_PORT, DIAGNOSTIC_PORTS, SENSOR_PORTS,
                             Fault, GaitState)


@pytest.fixture(scope="module")
def stream(params):
    """2.1 s of walking (a 60 Nm push at t < 0.15 s and a fast segment at
    1.0-1.3 s make limits active) with injected faults and a flight."""
    s = walking_stream(params, 700)
    d = {k: v.copy() for k, v in s.data.items()}
    d["joint_velocity"][100, 1] = np.nan          # sensor NaN
    d["grf_left"][150, 1] = np.nan                # GRF NaN: held
    d["grf_right"][151, 1] = -50.0                # negative vertical GRF
    d["joint_torque_measured"][200, 2] = np.inf   # estimate held
    d["backpack_pitch"][250, 0] = np.nan
    d["grf_left"][400:470] = 0.0                  # 210 ms off the ground
    d["grf_right"][400:470] = 0.0
    return SensorStream(s.t, d)


def run_side_by_side(params, wbd, stream, n=None, **kw):
    """Both Diagrams over the stream; returns the fused system and what
    was seen (states, QP paths, fault bits)."""
    multi = DiagramTicker(make_wecc_controller(params, dynamics=wbd, **kw),
                          period=params.control_period)
    fused_d = make_wecc_controller(params, dynamics=wbd, fused=True, **kw)
    fused = DiagramTicker(fused_d, period=params.control_period)
    tick = fused_d.GetSubsystemByName("wecc_tick")
    seen = {"states": set(), "paths": set(), "faults": 0}
    for k in range(n or stream.n):
        r = stream.tick(k)
        multi(r)
        fused(r)
        a, b = multi.outputs(), fused.outputs()
        for name in a:
            # Same kernels in the same order: equal to rounding (bitwise in
            # practice).
            np.testing.assert_allclose(b[name], a[name], rtol=0, atol=1e-9,
                                       err_msg=f"tick {k}, port {name}")
        seen["states"].add(GaitState(int(b["gait_state"][0])))
        seen["faults"] |= int(b["fault"][0])
        if tick.controller.qp is not None:
            seen["paths"].add(tick.controller.qp.last_path)
    return tick, seen


def test_fused_equals_multi_system_over_walking_with_faults(params, wbd,
                                                            stream):
    _, seen = run_side_by_side(params, wbd, stream)
    # The stream exercised every gait state, both QP paths (closed form
    # when no limit binds, OSQP when one does) and the fault handling.
    assert seen["states"] == set(GaitState)
    assert seen["paths"] == {"closed_form", "osqp"}
    for bit in (Fault.GRF_INVALID, Fault.SENSOR_INVALID):
        assert seen["faults"] & bit


def test_fused_equals_multi_system_haptic_fsr(params, wbd, stream):
    run_side_by_side(params, wbd, stream, n=300, mode="haptic",
                     use_horizontal_grf=False,
                     estimator_inertia="none")


@pytest.mark.parametrize("kw", [{"estimator_method": "eq19"},
                                {"qp_solver": "rebuilt"}])
def test_fused_other_configurations(params, wbd, stream, kw):
    # eq19 runs the pure-function path, "rebuilt" the kernel with the QP
    # rebuilt every tick: both still equal the multi-system Diagram.
    run_side_by_side(params, wbd, stream, n=40, **kw)


def test_fused_port_contract_and_period(params, wbd):
    d = make_wecc_controller(params, dynamics=wbd, fused=True)
    ins = {d.get_input_port(i).get_name(): d.get_input_port(i).size()
           for i in range(d.num_input_ports())}
    outs = {d.get_output_port(i).get_name(): d.get_output_port(i).size()
            for i in range(d.num_output_ports())}
    assert ins == SENSOR_PORTS
    assert outs == {**DIAGNOSTIC_PORTS, COMMAND_PORT[0]: COMMAND_PORT[1]}
    attr = d.GetUniquePeriodicDiscreteUpdateAttribute()
    assert attr.period_sec() == pytest.approx(0.003) and attr.offset_sec() == 0


@pytest.mark.parametrize("mode,fsr", [("ratio", False), ("absolute", False),
                                      ("ratio", True)])
def test_compiled_gait_step_equals_gait_update(params, rng, mode, fsr):
    cfg = GaitConfig.from_params(params, use_horizontal_grf=not fsr,
                                 negative_force_tolerance=2.0)
    cfg = GaitConfig(**{**cfg.__dict__, "f_lim_mode": mode})
    c = np.zeros(18)
    c[_C_ABSOLUTE] = float(mode == "absolute")
    c[_C_RATIO], c[_C_FABS] = cfg.f_lim_ratio, cfg.f_lim_absolute
    c[_C_FLIGHT], c[_C_DEBOUNCE] = cfg.flight_force, cfg.debounce
    c[_C_USE_H], c[_C_GAMMA_MAX] = float(cfg.use_horizontal_grf), cfg.gamma_max
    c[_C_NEG_TOL] = cfg.negative_force_tolerance
    special = [np.nan, np.inf, -3.0, -1.0, 0.0, 0.5, 15.0, 2000.0]
    for _ in range(400):
        mem = GaitMemory(state=GaitState(int(rng.integers(0, 4))),
                         t_change=float(rng.choice([-1e9, 0.0, 0.05])),
                         alpha=float(rng.uniform()), gamma=0.1,
                         grf=tuple(rng.uniform(-20, 400, 4)))
        grf = rng.uniform(-30, 600, 4)
        for i in np.nonzero(rng.uniform(size=4) < 0.2)[0]:
            grf[i] = rng.choice(special)
        t = float(rng.choice([0.1, 0.149, 0.2, 0.3]))
        ref = gait_update(mem, grf[:2], grf[2:], t, cfg)
        x = np.zeros(STATE_SIZE)
        x[SLICES["gait_state"]] = float(mem.state)
        x[SLICES["t_change"]] = mem.t_change
        x[SLICES["alpha"]] = mem.alpha
        x[SLICES["grf"]] = mem.grf
        out = np.empty(9)
        _gait_core(x, grf[:2], grf[2:], t, c, out)
        np.testing.assert_array_equal(
            out, [float(ref.state), ref.t_change, ref.alpha, ref.gamma,
                  float(ref.fault), *ref.grf])
