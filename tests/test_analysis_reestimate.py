"""Offline whole-body re-estimation: γ = 0 (Fig. 10) on a static double
stance, and the paper's basis for every condition reproducing the online
WECC estimate of a simulated walk exactly."""

import numpy as np
import pytest

from exo_drake.control.blocks.acceleration import acceleration_estimate
from exo_drake.control.blocks.estimator import estimate
from exo_drake.control.blocks.stance_dynamics import compute_tick_dynamics
from exo_drake.control.reestimate import whole_body_estimate
from exo_drake.runs.simulation import run_simulation
from exo_drake.config.scenario import load_scenario
from exo_drake.station import make_station
from exo_drake.dynamics.whole_body import WholeBodyDynamics
from exo_drake.config.params import GRAVITY, load_params
from exo_drake.ports import GaitState

pytestmark = pytest.mark.slow  # closed-loop simulations: -m 'not slow' skips


def test_gamma0_recovers_interaction_torque_without_horizontal_grf():
    # A static double stance whose ground forces are vertical and carry the
    # exo's weight (F_l = (0, α W), F_r = (0, (1-α) W), W = m_exo g): the
    # only consistent data for a 5-vector τ_int. τ_joint is built from the
    # left-stance model; the γ = 0 estimate must return τ_int exactly.
    p = load_params()
    wbd = WholeBodyDynamics(p)
    q = np.array([0.05, 0.3, -0.2, -0.15, -0.1])
    v = np.zeros(5)
    alpha = 0.6
    W = p.exo_mass * GRAVITY
    ss = wbd.stance_all(q, v)
    F_r = np.array([0.0, (1 - alpha) * W])
    tau_int = np.array([0.0, 3.0, -2.0, 1.5, 4.0])
    rhs = ss.ls.g - ss.J_r_ls.T @ F_r  # = Sᵀ τ_joint + τ_int
    tau_int[0] = rhs[0]  # the backpack row has no joint torque
    tau_joint = (rhs - tau_int)[1:]
    # The right-stance model sees the same data (consistency of the case).
    F_l = np.array([0.0, alpha * W])
    assert ss.rs.g - ss.J_l_rs.T @ F_l - np.r_[0.0, tau_joint] == pytest.approx(
        tau_int, abs=1e-6)
    n = 3
    log = {"q": np.tile(q, (n, 1)), "v": np.zeros((n, 5)),
           "joint_torque_measured": np.tile(tau_joint, (n, 1)),
           "gait_state": np.array([GaitState.LEFT_STANCE, GaitState.DOUBLE_STANCE,
                                   GaitState.DOUBLE_STANCE], dtype=float),
           "alpha": np.full(n, alpha), "gamma": np.full(n, 0.3)}
    out = whole_body_estimate(log, p, gamma=0.0)
    # Single stance: eq. 15, the left-stance residual (γ plays no role).
    assert out[0] == pytest.approx(rhs - np.r_[0.0, tau_joint] + ss.J_r_ls.T @ F_r,
                                   abs=1e-6)
    assert out[1] == pytest.approx(tau_int, abs=1e-6)
    assert out[2] == pytest.approx(tau_int, abs=1e-6)
    # The logged, wrong γ (0.3) changes the double-stance estimate.
    wrong = whole_body_estimate(log, p)
    assert np.max(np.abs(wrong[1] - tau_int)) > 0.5
    assert out[0] == pytest.approx(wrong[0])


def test_needs_strain_gauge_torques():
    with pytest.raises(KeyError, match="joint_torque_measured"):
        whole_body_estimate({"tau_int_estimate": np.zeros((2, 5))}, load_params())


def test_offline_estimate_reproduces_the_online_wecc_estimate():
    # The controller logs its direct-feedthrough estimate at the tick of
    # the sensors and gait state it used: offline, the same function on the
    # logged values gives the same numbers (so the simplified and no-drive
    # logs get the WECC estimate the paper reports, Appendix A).
    r = run_simulation(load_scenario(None, ["duration=2.0"]))
    params = make_station(r.scenario).params     # the subject-fitted exo
    wb = whole_body_estimate(r.log, params)
    np.testing.assert_allclose(wb, r.log["tau_int_estimate"], atol=1e-9)
    assert np.max(np.abs(wb)) > 5.0


@pytest.mark.parametrize("inertia, gamma", [("none", None), ("none", 0.0),
                                            ("online", None)])
def test_the_log_kernel_is_the_blocks_tick_by_tick(inertia, gamma):
    # One kernel over the log calls the stance-dynamics and estimator steps
    # the blocks call once per tick: bit for bit the same estimates, in
    # every gait state, with γ logged or fixed, the inertial term, and
    # invalid samples (NaN: the held estimate).
    p = load_params()
    wbd = WholeBodyDynamics(p)
    rng = np.random.default_rng(4)
    n = 300
    q = np.array([0.05, 0.3, -0.2, -0.15, -0.1]) + 0.2 * rng.standard_normal((n, 5))
    v = rng.standard_normal((n, 5))
    q[[17, 200]] = np.nan
    log = {"q": q, "v": v, "t": np.arange(n) * p.control_period,
           "joint_torque_measured": 10.0 * rng.standard_normal((n, 4)),
           "gait_state": rng.choice([float(s) for s in GaitState], n),
           "alpha": rng.uniform(0, 1, n), "gamma": rng.uniform(0, 1, n)}
    out = whole_body_estimate(log, p, gamma=gamma, inertia=inertia)
    gam = log["gamma"] if gamma is None else np.full(n, gamma)
    qdd = (None if inertia == "none"
           else acceleration_estimate(v, p.control_period))
    last = None
    for i in range(n):
        dyn = compute_tick_dynamics(wbd, q[i], v[i], log["gait_state"][i],
                                    log["alpha"][i])
        last = estimate(dyn, log["joint_torque_measured"][i], float(gam[i]),
                        None if qdd is None else qdd[i], last=last).tau_int
        np.testing.assert_array_equal(out[i], last)
    assert np.all(np.isfinite(out)) and np.max(np.abs(out)) > 1.0
