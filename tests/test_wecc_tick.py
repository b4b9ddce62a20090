"""WeccTick (make_wecc_controller(form="fused")): the whole WECC tick in one
LeafSystem, the blocks' compiled step functions in the Diagram's order,
gives the multi-system Diagram's outputs, tick by tick, over a recorded
walking stream with faults, in every configuration."""

import contextlib

import numpy as np
import pytest

from exo_drake.runs.bench import DiagramTicker, SensorStream, walking_stream
from exo_drake.reference.virtual_mass_qp import RebuiltSolver
from exo_drake.control.factory import (ControllerConfig, EstimatorOptions,
                                       make_wecc_controller)
from exo_drake.ports import (COMMAND_PORT, DIAGNOSTIC_PORTS,
                             HELD_FEEDTHROUGH_PORT, SENSOR_PORTS, Fault,
                             GaitState)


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
    rebuilt = kw.pop("solver", None) == "rebuilt"
    est = {k.removeprefix("estimator_"): kw.pop(k) for k in list(kw)
           if k.startswith("estimator_")}

    def make(form):   # one solver object per controller
        return make_wecc_controller(
            params, ControllerConfig(form=form,
                                     estimator=EstimatorOptions(**est), **kw),
            dynamics=wbd, solver=RebuiltSolver() if rebuilt else None)
    multi = DiagramTicker(make("diagram"), period=params.control_period)
    fused_d = make("fused")
    fused = DiagramTicker(fused_d, period=params.control_period)
    tick = fused_d.GetSubsystemByName("wecc_tick")
    seen = {"states": set(), "paths": set(), "faults": 0}
    feedthrough = [fused_d.GetOutputPort(p) for p in ("tau_int_estimate",
                                                      "fault")]
    for k in range(n or stream.n):
        r = stream.tick(k)
        multi(r)
        fused.load(r)
        before = np.concatenate([p.Eval(fused.context) for p in feedthrough])
        fused.step()
        a, b = multi.outputs(), fused.outputs()
        # the held copy, which the update kernel computes on its way, is the
        # feedthrough kernel's value before the update: the same steps, bit
        # for bit
        np.testing.assert_array_equal(b[HELD_FEEDTHROUGH_PORT[0]], before,
                                      err_msg=f"tick {k}, held feedthrough")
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


@pytest.mark.parametrize("kw", [
    {"estimator_method": "eq19"}, {"solver": "rebuilt"},
    {"solver": "drake"}, {"mode": "haptic", "haptic_filter_order": 2}])
def test_fused_other_configurations(params, wbd, stream, kw):
    # The literal eq. 19, the QP rebuilt or solved by Drake every tick, the
    # second-order haptic filter: still equal to the multi-system Diagram.
    run_side_by_side(params, wbd, stream, n=60, **kw)


@pytest.mark.parametrize("inertia", ["commanded", "measured"])
def test_fused_with_the_inertial_term(params, wbd, stream, inertia):
    # M q̈ in the estimate from the QP's last command or from the measured
    # accelerations: the fused tick wires q̈ as the Diagram does (over the
    # NaN velocity at tick 100 and the flight).
    _, seen = run_side_by_side(params, wbd, stream, n=500,
                               estimator_inertia=inertia)
    assert seen["faults"] & Fault.SENSOR_INVALID


def test_fused_port_contract_and_period(params, wbd):
    d = make_wecc_controller(params, dynamics=wbd)
    ins = {d.get_input_port(i).get_name(): d.get_input_port(i).size()
           for i in range(d.num_input_ports())}
    outs = {d.get_output_port(i).get_name(): d.get_output_port(i).size()
            for i in range(d.num_output_ports())}
    assert ins == SENSOR_PORTS
    assert outs == {**DIAGNOSTIC_PORTS, COMMAND_PORT[0]: COMMAND_PORT[1],
                    HELD_FEEDTHROUGH_PORT[0]: HELD_FEEDTHROUGH_PORT[1]}
    attr = d.GetUniquePeriodicDiscreteUpdateAttribute()
    assert attr.period_sec() == pytest.approx(0.003) and attr.offset_sec() == 0


def _with_load_cells(stream):
    """The stream with load cells: the person's load on each plate 70 % of
    its vertical force (downward) and half its horizontal one, a NaN pair
    at tick 120 (a dropped reading), an implausible one at 130."""
    d = dict(stream.data)
    for side in ("left", "right"):
        g = stream.data[f"grf_{side}"]
        d[f"load_cell_{side}"] = np.c_[-0.5 * g[:, 0], -0.7 * g[:, 1]]
    d["load_cell_left"][120] = np.nan
    d["load_cell_right"][130, 1] = -1.0e5
    return SensorStream(stream.t, d)


@pytest.mark.parametrize("kw", [
    {"double_stance": "closed_chain"},
    {"double_stance": "closed_chain", "estimator_foot_forces": "load_cells",
     "estimator_inertia": "measured", "estimator_inertia_gain": 0.5},
    {"estimator_foot_forces": "load_cells"}])
def test_fused_closed_chain_and_load_cells(params, wbd, stream, kw):
    """The closed-chain QP, the load cells in eqs. 16-17 and β M q̈: both
    forms equal tick for tick over the faulted walk (a dropped and an
    implausible load cell reading included), through single and double
    stance and the flight."""
    cells = "estimator_foot_forces" in kw
    s = _with_load_cells(stream) if cells else stream
    with (pytest.warns(RuntimeWarning, match="no load cell readings")
          if cells else contextlib.nullcontext()):
        _, seen = run_side_by_side(params, wbd, s, n=500, **kw)
    assert seen["states"] == set(GaitState)
    if cells:
        assert seen["faults"] & Fault.GRF_INVALID

