"""StanceDynamics: the current state's dynamics (eqs. 1, 4-7, 16-17), once
per tick."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Sine

from exo_drake.control.blocks.estimator_system import InteractionTorqueEstimator
from exo_drake.control.blocks.stance_dynamics import (StanceDynamics,
                                                      TickDynamics,
                                                      compute_tick_dynamics,
                                                      gait_state_from_code)
from exo_drake.control.blocks.virtual_mass_qp import VirtualMassQP
from exo_drake.ports import GaitState
from conftest import random_posture

FL, LS, RS, DS = (GaitState.FLIGHT, GaitState.LEFT_STANCE,
                  GaitState.RIGHT_STANCE, GaitState.DOUBLE_STANCE)


@pytest.fixture(scope="module")
def system(params, wbd):
    return StanceDynamics(params, dynamics=wbd)


def evaluate(system, q, v, state, alpha) -> TickDynamics:
    ctx = system.CreateDefaultContext()
    system.GetInputPort("q").FixValue(ctx, q)
    system.GetInputPort("v").FixValue(ctx, v)
    system.GetInputPort("gait_state").FixValue(ctx, [float(state)])
    system.GetInputPort("alpha").FixValue(ctx, [alpha])
    return system.GetOutputPort("dynamics").Eval(ctx)


def assert_dyn_equal(a, b):
    for x, y in zip(a, b):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-12)


def test_ports(system):
    for name, n in (("q", 5), ("v", 5), ("gait_state", 1), ("alpha", 1)):
        assert system.GetInputPort(name).size() == n
    assert system.num_output_ports() == 1
    assert system.get_output_port(0).get_name() == "dynamics"


@pytest.mark.parametrize("state,alpha", [(LS, 0.3), (RS, 0.7), (DS, 0.0),
                                         (DS, 0.35), (DS, 1.0), (FL, 0.6)])
def test_output_equals_whole_body_dynamics(system, wbd, params, rng, state,
                                           alpha):
    for q in random_posture(rng, params, 3):
        v = rng.normal(size=5)
        out = evaluate(system, q, v, state, alpha)
        assert out.valid and out.gait_state == state
        ls, rs = wbd.stance("left", q, v), wbd.stance("right", q, v)
        assert_dyn_equal(out.ls, ls)
        assert_dyn_equal(out.rs, rs)
        np.testing.assert_allclose(out.J_r_ls,
                                   wbd.free_ankle_jacobian("left", q),
                                   atol=1e-12)
        np.testing.assert_allclose(out.J_l_rs,
                                   wbd.free_ankle_jacobian("right", q),
                                   atol=1e-12)
        if state == LS:
            # α input ignored: single stance is exactly the ls model (α = 1).
            assert out.alpha == 1.0
            assert_dyn_equal(out.current, ls)
        elif state == RS:
            assert out.alpha == 0.0
            assert_dyn_equal(out.current, rs)
        else:  # double stance and flight: eqs. 5-7 at the given α
            assert out.alpha == alpha
            assert_dyn_equal(out.current, wbd.double_stance(alpha, q, v))


def test_alpha_is_clipped_and_unknown_codes_are_flight(system, rng, params):
    q = random_posture(rng, params)[0]
    out = evaluate(system, q, np.zeros(5), DS, 1.3)
    assert out.alpha == 1.0  # clipped into [0, 1]
    assert gait_state_from_code(7.0) == FL
    assert gait_state_from_code(float("nan")) == FL
    assert gait_state_from_code(2.0) == RS


@pytest.mark.parametrize("bad", ["q", "v", "alpha"])
def test_invalid_inputs_give_invalid_nan_dynamics(system, rng, params, bad):
    q = random_posture(rng, params)[0]
    v = np.zeros(5)
    alpha = 0.5
    if bad == "q":
        q[2] = np.nan
    elif bad == "v":
        v[4] = np.inf
    else:
        alpha = np.nan
    out = evaluate(system, q, v, DS, alpha)
    assert not out.valid
    assert np.isnan(out.current.M).all() and np.isnan(out.J_r_ls).all()


def test_nan_alpha_does_not_matter_in_single_stance(system, rng, params):
    q = random_posture(rng, params)[0]
    assert evaluate(system, q, np.zeros(5), LS, np.nan).valid


def _counting_diagram(params, wbd):
    """q varies with time, so every tick has new inputs; the estimator and
    the QP both read ``dynamics``."""
    b = DiagramBuilder()
    dyn = b.AddSystem(StanceDynamics(params, dynamics=wbd))
    est = b.AddSystem(InteractionTorqueEstimator(params))
    qp = b.AddSystem(VirtualMassQP(params))
    q_src = b.AddSystem(Sine(amplitudes=np.full(5, 0.2),
                             frequencies=np.full(5, 3.0),
                             phases=np.array([0.0, 0.5, 1.0, 1.5, 2.0])))
    def const(x):
        return b.AddSystem(ConstantVectorSource(np.asarray(x, float)))

    b.Connect(q_src.get_output_port(0), dyn.GetInputPort("q"))
    b.Connect(const(np.zeros(5)).get_output_port(), dyn.GetInputPort("v"))
    b.Connect(const([float(DS)]).get_output_port(),
              dyn.GetInputPort("gait_state"))
    b.Connect(const([0.6]).get_output_port(), dyn.GetInputPort("alpha"))
    b.Connect(dyn.GetOutputPort("dynamics"), est.GetInputPort("dynamics"))
    b.Connect(const([5.0, -3.0, 10.0, 2.0]).get_output_port(),
              est.GetInputPort("joint_torque_measured"))
    b.Connect(const([0.05]).get_output_port(), est.GetInputPort("gamma"))
    b.Connect(dyn.GetOutputPort("dynamics"), qp.GetInputPort("dynamics"))
    b.Connect(est.GetOutputPort("tau_int_estimate"),
              qp.GetInputPort("tau_int_estimate"))
    b.Connect(const(np.zeros(5)).get_output_port(),
              qp.GetInputPort("tau_int_desired"))
    b.Connect(const(np.zeros(5)).get_output_port(), qp.GetInputPort("v"))
    b.Connect(const(np.zeros(4)).get_output_port(),
              qp.GetInputPort("tau_friction"))
    return b.Build(), dyn, est, qp


def test_computed_once_per_tick_for_two_readers(params, wbd):
    diagram, dyn, est, qp = _counting_diagram(params, wbd)
    ctx = diagram.CreateDefaultContext()
    dyn.num_calcs = est.num_calcs = 0
    diagram.EvalUniquePeriodicDiscreteUpdate(ctx)
    # One tick: the estimator's and the QP's updates both read dynamics (and
    # the QP reads the estimate), yet each is computed exactly once.
    assert dyn.num_calcs == 1 and est.num_calcs == 1

    dyn.num_calcs = est.num_calcs = 0
    sim = Simulator(diagram)
    sim.Initialize()
    n_ticks = 20
    # Updates at t = 0, dt, ..., (n-1) dt: the one at t_final is not run.
    sim.AdvanceTo((n_ticks - 0.5) * params.control_period)
    assert dyn.num_calcs == n_ticks
    assert est.num_calcs == n_ticks
    # And the QP really used them: its status is SOLVED (0).
    qp_ctx = qp.GetMyContextFromRoot(sim.get_context())
    assert qp.GetOutputPort("solver_status").Eval(qp_ctx)[0] == 0.0


def test_pure_function_matches_system(system, wbd, rng, params):
    q = random_posture(rng, params)[0]
    v = rng.normal(size=5)
    a = compute_tick_dynamics(wbd, q, v, float(DS), 0.4)
    b = evaluate(system, q, v, DS, 0.4)
    assert_dyn_equal(a.current, b.current)
