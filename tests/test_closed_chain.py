"""The double-stance pieces of the closed-chain WECC: the ankles'
kinematics (dynamics/kernels.py), the estimate with the exo's own ankle
forces (estimator.estimate_split_core) and the closed-chain QP
(control/blocks/closed_chain.py), each against data synthesised from the
whole-body dynamics or against an independent solve."""

import numpy as np
import pytest
from scipy.linalg import null_space
from scipy.optimize import minimize

from exo_drake.control.blocks.closed_chain import (
    FREE, HEEL, NX, PINNED, TOE, ClosedChainConfig, closed_chain_finish,
    closed_chain_problem, contact_core)
from exo_drake.control.blocks.closed_chain_qp import ClosedChainSolver
from exo_drake.config.controller import (ClosedChainOptions,
                                         ControllerConfig, EstimatorOptions)
from exo_drake.control.blocks.estimator import (EstimatorConfig,
                                                estimate_forces_core,
                                                estimate_split_tick)
from exo_drake.control.blocks.qp_problem import (R_QDD, R_TAU, QpConfig)
from exo_drake.control.blocks.stance_dynamics import compute_tick_dynamics
from exo_drake.control.blocks.sensor_plausibility import (
    PlausibilityConfig, check_load_cells_core)
from exo_drake.control.blocks.virtual_mass_qp import VirtualMassController
from exo_drake.control.fused.wecc import WeccConfig, WeccTick, initial_state
from exo_drake.dynamics.kernels import ankle_terms, planar_stances
from exo_drake.runs.bench import walking_stream
from exo_drake.ports import SENSOR_PORTS, Fault, GaitState
from conftest import random_posture

DS, LS = GaitState.DOUBLE_STANCE, GaitState.LEFT_STANCE


def contact(cfg, state, ankles, grf):
    """contact_core in Python (its compiled twin runs inside problem_core)."""
    return contact_core.py_func(cfg, int(state), np.asarray(ankles, float),
                                np.asarray(grf, float))


def test_ankle_terms_are_the_ankles_and_their_q_ddot_zero_acceleration(
        wbd, params, rng):
    """A (2, 2) equals WholeBodyDynamics.ankle_position; a is the second
    derivative of the ankle's position along q(t) = q + v t (q̈ = 0),
    central differences at h = 1e-4 s (truncation O(h²) ~ 1e-8)."""
    h = 1e-4
    for q in random_posture(rng, params, 5):
        v = rng.normal(size=5)
        A, a = ankle_terms(wbd.planar, q, v)
        for k, side in enumerate(("left", "right")):
            np.testing.assert_allclose(A[k], wbd.ankle_position(side, q),
                                       atol=1e-12)
            fd = (wbd.ankle_position(side, q + v * h)
                  - 2.0 * wbd.ankle_position(side, q)
                  + wbd.ankle_position(side, q - v * h)) / h**2
            np.testing.assert_allclose(a[k], fd, atol=1e-5)


def _moving_double_stance(wbd, rng, q, *, load, alpha_plates):
    """Both ankles on the ground, q̈ in the null space of both ankle
    constraints (v = 0); a person's wrench in flight coordinates with a
    net force; the exo's own ankle forces Γ chosen; the plates read G = Γ
    − L (L the person's load on each plate, both plates loaded, so
    entirely the ground's); τ_joint from the flight model's joint rows and
    the base rows closing the person's net force."""
    hip = -wbd.ankle_position("left", q)
    q_fly = np.r_[hip, q]
    Jl, Jr = (wbd.flight_ankle_jacobian(s, q_fly) for s in ("left", "right"))
    qdd_fly = null_space(np.vstack([Jl, Jr])) @ rng.normal(size=3) * 2.0
    fl = wbd.flight(q_fly, np.zeros(7))
    Gam_l = np.array([20.0, 150.0])
    Gam_r = np.array([-30.0, 60.0])
    tau_fly = np.r_[0.0, 0.0, rng.normal(size=5) * 8.0]
    lhs = fl.M @ qdd_fly + fl.b + fl.g - Jl.T @ Gam_l - Jr.T @ Gam_r
    # the person's net force and backpack-row moment from the base rows
    tau_fly[:3] = lhs[:3]
    tau_joint = lhs[3:] - tau_fly[3:]
    W = 1000.0
    G = np.r_[Gam_l - load[:2], Gam_r - load[2:]]
    G[1] = alpha_plates * W
    G[3] = (1.0 - alpha_plates) * W
    load = load.copy()
    load[1], load[3] = Gam_l[1] - G[1], Gam_r[1] - G[3]
    tau_ls = tau_fly[2:] - Jl[:, 2:].T @ tau_fly[:2]
    tau_rs = tau_fly[2:] - Jr[:, 2:].T @ tau_fly[:2]
    return qdd_fly[2:], tau_joint, G, load, tau_ls, tau_rs


@pytest.mark.parametrize("alpha_plates", [0.3, 0.7])
def test_load_cell_estimate_is_the_true_interaction_in_both_stance_models(
        wbd, params, rng, alpha_plates):
    """With the exo's own ankle forces measured (plate − person's load),
    eqs. 16-17 give τ_ls and τ_rs exactly -- the person's wrench with a
    net force, seen from each pinned ankle -- and τ_int their α-blend by
    the plates, as the ground truth defines it; the trailing foot's Γ
    includes what its exo leg pulls (no clip)."""
    cfg = EstimatorConfig.make(use_acceleration=True, load_cells=True)
    for q in random_posture(rng, params, 3):
        load = np.array([-10.0, -400.0, 15.0, -300.0])
        qdd, tau_joint, G, L, t_ls, t_rs = _moving_double_stance(
            wbd, rng, q, load=load, alpha_plates=alpha_plates)
        d = compute_tick_dynamics(wbd, q, np.zeros(5), float(DS), 0.5)
        tau, tls, trs, fault, used = estimate_split_tick(
            cfg, int(DS), 0.5, True, d.ls.M, d.ls.b, d.ls.g, d.rs.M, d.rs.b,
            d.rs.g, d.J_r_ls, d.J_l_rs, tau_joint, 0.0, qdd, np.zeros(5), G, L)
        assert used and fault == 0
        np.testing.assert_allclose(tls, t_ls, atol=1e-8)
        np.testing.assert_allclose(trs, t_rs, atol=1e-8)
        np.testing.assert_allclose(
            tau, alpha_plates * t_ls + (1 - alpha_plates) * t_rs, atol=1e-8)
        # β = 0.5 halves the inertial term in both models
        half = cfg._replace(inertia_gain=0.5)
        _, tls_h, _, _, _ = estimate_split_tick(
            half, int(DS), 0.5, True, d.ls.M, d.ls.b, d.ls.g, d.rs.M, d.rs.b,
            d.rs.g, d.J_r_ls, d.J_l_rs, tau_joint, 0.0, qdd, np.zeros(5), G, L)
        np.testing.assert_allclose(tls - tls_h, 0.5 * d.ls.M @ qdd, atol=1e-8)


def test_without_load_cells_the_estimate_is_the_papers(wbd, params, rng):
    """No load cells (NaN readings, or the option off): τ_int is
    estimate_core's bounded solve (eqs. 16-19 with α, γ) bit for bit, and
    τ_ls, τ_rs are its two stance blocks with its foot forces."""
    on = EstimatorConfig.make(load_cells=True)
    off = EstimatorConfig.make()
    q = random_posture(rng, params, 1)[0]
    d = compute_tick_dynamics(wbd, q, np.zeros(5), float(DS), 0.6)
    tj = rng.normal(size=4) * 10.0
    nan = np.full(4, np.nan)
    args = (int(DS), 0.6, True, d.ls.M, d.ls.b, d.ls.g, d.rs.M, d.rs.b,
            d.rs.g, d.J_r_ls, d.J_l_rs, tj, 0.1, np.zeros(5), np.zeros(5))
    grf = np.array([10.0, 500.0, -5.0, 300.0])
    a = estimate_split_tick(on, *args, grf, nan)
    b = estimate_split_tick(off, *args, grf, np.zeros(4))
    sol, _ = estimate_forces_core.py_func(off, *args)
    for x in (a, b):
        assert not x[4]
        np.testing.assert_array_equal(x[0], sol[:5])
    m_ls = d.ls.b + d.ls.g - np.r_[0.0, tj]
    np.testing.assert_allclose(a[1], m_ls - d.J_r_ls.T @ sol[7:9], atol=1e-9)


@pytest.fixture(scope="module")
def cc(params):
    return ClosedChainConfig.from_params(
        params, ClosedChainOptions(effort_weight=1e-9))


def test_contact_modes_from_the_ankles_heights(cc):
    """Leading (larger x) and trailing ankle: the trailing one 40 mm above
    the leading: it pivots about its toe, its ankle r from the toe centre,
    e from the toe to the ankle; the leading ankle 20 mm above the
    trailing one: the leading foot pivots about its heel (a dorsiflexed
    foot lifts its ankle) and the trailing one is pinned; within 3 mm: both
    pinned, the more loaded plate's foot p. One plate unloaded: the loaded
    foot p, the other free (the plates decide, not the gait state). The contact weight is the free foot's plate share
    over 0.25, at most 1."""
    grf = np.array([0.0, 600.0, 0.0, 100.0])
    lead, trail = [0.25, -0.80], [-0.20, -0.76]
    left, mode, e, r, c = contact(cc, DS, np.array([lead, trail]), grf)
    assert left and mode == TOE
    assert r == pytest.approx(np.hypot(cc.toe, cc.ankle_height))
    ground = lead[1] - cc.ankle_height
    pivot = np.array(trail) - r * e
    assert pivot[1] == pytest.approx(ground) and pivot[0] > trail[0]
    assert np.linalg.norm(e) == pytest.approx(1.0)
    assert c == pytest.approx((100.0 / 700.0) / 0.25)
    left, mode, e, r, c = contact(cc, DS, np.array([[0.25, -0.78],
                                                   [-0.20, -0.80]]), grf)
    assert not left and mode == HEEL
    pivot = np.array([0.25, -0.78]) - r * e
    assert pivot[1] == pytest.approx(-0.80 - cc.ankle_height)
    assert pivot[0] < 0.25 and c == pytest.approx(1.0)   # share 6/7
    left, mode, _, _, _ = contact(cc, DS, np.array([[0.25, -0.800],
                                                   [-0.20, -0.801]]), grf)
    assert left and mode == PINNED
    # single stance is where the other plate carries nothing, whatever the
    # gait state machine holds
    left, mode, _, _, c = contact(cc, DS, np.array([lead, trail]),
                                  np.array([0.0, 700.0, 0.0, 0.0]))
    assert left and mode == FREE and c == 0.0
    left, mode, _, _, c = contact(cc, LS, np.array([lead, trail]), grf)
    assert left and mode == TOE


def _solve(cfg, state, q, v, wbd, tau, grf, load=np.zeros(4), tau_f=None):
    S, J = planar_stances(wbd.planar, q, v)
    A, a = ankle_terms(wbd.planar, q, v)
    tau_f = np.zeros(4) if tau_f is None else tau_f
    out = closed_chain_problem(cfg, int(state), v, S, J, A, a, tau, tau, tau,
                               np.zeros(5), tau_f, grf, load)
    x, st = ClosedChainSolver().solve(*out[:5], (out[5][0], out[5][1]))
    return out, x, st, S, J, a


def test_single_stance_is_the_papers_qp(wbd, params, rng):
    """The free mode is eqs. 21-27 as the paper's QP solves them (the
    unweighted norm, the backpack row of eq. 24 an equality): with ε → 0
    the same q̈ and τ, whether the closed-form point or the OSQP solve
    gives the paper's."""
    cfg = ClosedChainConfig.from_params(
        params, ClosedChainOptions(effort_weight=1e-9))
    paper = VirtualMassController(QpConfig.from_params(params))
    grf = np.array([0.0, 700.0, 0.0, 0.0])
    for q in random_posture(rng, params, 4):
        v = rng.normal(size=5) * 0.3
        tau = rng.normal(size=5) * 5.0
        out, x, st, S, J, a = _solve(cfg, LS, q, v, wbd, tau, grf)
        assert int(out[5][1]) == FREE and int(st) == 0
        d = compute_tick_dynamics(wbd, q, v, float(LS), 1.0)
        res = paper.compute(d, tau, np.zeros(5), v, np.zeros(4), int(LS))
        np.testing.assert_allclose(x[:5], res.qdd, atol=1e-4)
        np.testing.assert_allclose(x[7:], res.tau, atol=1e-3)


def test_pinned_double_stance_keeps_both_ankles_and_spends_no_effort_in_the_null_space(
        wbd, params):
    """Both feet flat: the solution keeps the free ankle's acceleration at
    −J̇ q̇ (the soft constraint at W_c = 1e4 leaves < 1e-3 m/s²), satisfies
    the dynamics with its ground force inside the cone, and moving along
    the co-contraction direction (Δτ = s c, the ground force along the
    ankle line) only raises ε|τ|²: the QP's τ has no component there."""
    cfg = ClosedChainConfig.from_params(params, ClosedChainOptions())
    q = np.radians([0.0, 15.0, 0.0, -15.0, 0.0])   # symmetric: flat feet
    A, _ = ankle_terms(wbd.planar, q, np.zeros(5))
    assert abs(A[0, 1] - A[1, 1]) < cfg.rock_threshold
    v = np.array([0.0, -0.3, 0.0, -0.3, 0.0])
    grf = np.array([0.0, 400.0, 0.0, 400.0])
    tau = np.array([0.0, 10.0, 3.0, -8.0, 2.0])
    out, x, st, S, J, a = _solve(cfg, DS, q, v, wbd, tau, grf)
    assert int(out[5][1]) == PINNED and int(st) == 0
    left = bool(out[5][0])
    k = 0 if left else 1
    Jf = J[k]
    af = a[1 - k] - a[k]
    assert np.abs(Jf @ x[:5] + af).max() < 1e-3
    Aeq, beq = out[2][:5], out[3][:5]
    np.testing.assert_allclose(Aeq @ x, beq, atol=1e-5)
    G = x[5:7]
    assert G[1] >= -1e-6 and abs(G[0]) <= cfg.friction * G[1] + 1e-6
    # the co-contraction direction: δy along the ankle line, Δτ = J_fᵀ δy
    line = np.array([Jf[1, 0], -Jf[0, 0]])
    dtau = (Jf.T @ line)[1:]
    assert abs(dtau @ x[7:]) < 1e-3 * np.linalg.norm(dtau) * np.linalg.norm(x[7:])


def test_a_toe_pivot_constrains_the_radial_acceleration_and_the_force_direction(
        wbd, params, rng):
    """The trailing foot on its toe: the ankle's acceleration along e is
    the centripetal −|v_t|²/r (plus J̇ q̇), the tangential one is free, and
    the foot's ground force lies along e."""
    cfg = ClosedChainConfig.from_params(params, ClosedChainOptions())
    q = np.radians([0.0, 20.0, -5.0, -10.0, -20.0])   # trailing ankle 22 mm up
    A, _ = ankle_terms(wbd.planar, q, np.zeros(5))
    assert A[0, 0] > A[1, 0] and A[1, 1] - A[0, 1] > cfg.rock_threshold
    v = np.array([0.0, -0.2, 0.1, 0.8, -1.5])
    grf = np.array([0.0, 500.0, 0.0, 200.0])
    tau = np.array([0.0, 5.0, 2.0, 20.0, 8.0])
    out, x, st, S, J, a = _solve(cfg, DS, q, v, wbd, tau, grf)
    assert int(out[5][1]) == TOE and bool(out[5][0]) and int(st) == 0
    _, mode, e, r, c = contact(cfg, DS, A, grf)
    Jf, af = J[0], a[1] - a[0]
    vf = Jf @ v
    vt = vf - e * (e @ vf)
    radial = e @ (Jf @ x[:5] + af)
    assert radial == pytest.approx(-(vt @ vt) / r, abs=2e-3)
    G = np.array([[e[0], -e[1]], [e[1], e[0]]]) @ x[5:7]
    assert abs(e[0] * G[1] - e[1] * G[0]) < 1e-6 and G @ e >= -1e-6


def test_solver_matches_an_independent_solve(wbd, params, rng):
    """The persistent workspace against scipy's SLSQP on the same data
    (objective ½xᵀPx + qᵀx, the 18 rows), at a double-stance tick with
    limits inactive: the same minimiser within the solvers' tolerances."""
    cfg = ClosedChainConfig.from_params(params, ClosedChainOptions())
    q = np.radians([0.0, 20.0, -5.0, -10.0, -20.0])
    v = np.array([0.0, -0.2, 0.1, 0.8, -1.5])
    grf = np.array([0.0, 500.0, 0.0, 200.0])
    tau = np.array([0.0, 5.0, 2.0, 20.0, 8.0])
    out, x, st, *_ = _solve(cfg, DS, q, v, wbd, tau, grf)
    P, qv, A, lo, hi = out[:5]
    Pf = np.triu(P) + np.triu(P, 1).T
    fin = np.isfinite(lo) & (lo > -1e29)
    fhi = np.isfinite(hi) & (hi < 1e29)
    eq = fin & fhi & (np.abs(hi - lo) < 1e-12)
    cons = [{"type": "eq", "fun": lambda z, i=i: A[i] @ z - lo[i]}
            for i in np.flatnonzero(eq)]
    cons += [{"type": "ineq", "fun": lambda z, i=i: A[i] @ z - lo[i]}
             for i in np.flatnonzero(fin & ~eq)]
    cons += [{"type": "ineq", "fun": lambda z, i=i: hi[i] - A[i] @ z}
             for i in np.flatnonzero(fhi & ~eq)]
    ref = minimize(lambda z: 0.5 * z @ Pf @ z + qv @ z, x, jac=lambda z: Pf @ z + qv,
                   constraints=cons, method="SLSQP",
                   options={"ftol": 1e-12, "maxiter": 500})
    assert ref.success
    f = lambda z: 0.5 * z @ Pf @ z + qv @ z  # noqa: E731
    assert f(x) <= f(ref.x) + 1e-4 * max(1.0, abs(f(ref.x)))
    np.testing.assert_allclose(x[7:], ref.x[7:], atol=0.05)


def test_finish_clips_and_falls_back_to_the_safe_command(params):
    """The result of a solve beyond the torque limit is clipped
    (COMMAND_CLIPPED); a failed solve commands the model's gravity plus
    the friction compensation, q̈ = 0, QP_FAILED (the paper's policy)."""
    lim = np.full(4, 80.0)
    g = np.array([0.0, 10.0, 5.0, -3.0, 2.0])
    tf = np.array([1.0, -1.0, 0.5, 0.0])
    x = np.zeros(NX)
    x[:5] = 1.0
    x[7:] = [100.0, 0.0, -90.0, 5.0]
    res = closed_chain_finish(np.zeros(5), True, 0, x, lim, g, tf)
    np.testing.assert_array_equal(res[R_TAU], [80.0, 0.0, -80.0, 5.0])
    np.testing.assert_array_equal(res[R_QDD], np.ones(5))
    assert int(res[15]) == 64
    res = closed_chain_finish(np.zeros(5), False, 3, x, lim, g, tf)
    np.testing.assert_allclose(res[R_TAU], g[1:] + tf)
    np.testing.assert_array_equal(res[R_QDD], 0.0)
    assert int(res[15]) == 4


def test_load_cell_plausibility(params):
    """A load cell pair beyond the plates' range (|F_z| or |F_x| >
    grf_vertical_max) becomes NaN with GRF_INVALID; a large shear with no
    vertical load (the strap pulling a lifted foot) is plausible; NaN (no
    load cells) passes without a fault bit; the 18 contract entries
    untouched."""
    cfg = PlausibilityConfig.from_params(params)
    u = np.r_[np.zeros(18), 5.0, -400.0, 3.0, -300.0]
    out, bits = check_load_cells_core.py_func(cfg, u, 18)
    np.testing.assert_array_equal(out, u)
    assert bits == 0
    bad = u.copy()
    bad[19] = -1.1 * params.plausibility.grf_vertical_max
    out, bits = check_load_cells_core.py_func(cfg, bad, 18)
    assert np.isnan(out[18:20]).all() and bits == int(Fault.GRF_INVALID)
    np.testing.assert_array_equal(out[20:], u[20:])
    shear = u.copy()
    shear[20], shear[21] = 80.0, 0.0
    assert check_load_cells_core.py_func(cfg, shear, 18)[1] == 0
    shear[20] = 1.1 * params.plausibility.grf_vertical_max
    assert check_load_cells_core.py_func(cfg, shear, 18)[1] == 1
    none = np.r_[np.zeros(18), np.full(4, np.nan)]
    out, bits = check_load_cells_core.py_func(cfg, none, 18)
    assert bits == 0 and np.isnan(out[18:]).all()


def test_fused_closed_chain_without_load_cells_falls_back_and_says_so_once(
        params):
    """The closed-chain WECC configured for load cells on a stream whose
    load cells read NaN: eqs. 16-17 take α and γ (the command equals the
    same controller configured without load cells, tick for tick), one
    RuntimeWarning for the whole stream."""
    def config(foot_forces):
        return ControllerConfig(double_stance="closed_chain",
                                estimator=EstimatorOptions(
                                    inertia="measured",
                                    foot_forces=foot_forces)).validate()
    with_cells = WeccTick(WeccConfig.from_params(params, config("load_cells")),
                          period=params.control_period)
    without = WeccTick(WeccConfig.from_params(params, config("plates")),
                       period=params.control_period)
    stream = walking_stream(params, 60)
    x1 = initial_state(with_cells.config)
    x2 = initial_state(without.config)
    with pytest.warns(RuntimeWarning, match="no load cell readings") as rec:
        for k in range(stream.n):
            d = stream.tick(k)
            u = np.concatenate([d[name] for name in SENSOR_PORTS])
            t = float(stream.t[k])
            x1 = with_cells.tick(np.r_[u, np.full(4, np.nan)], x1, t)
            x2 = without.tick(u, x2, t)
            np.testing.assert_array_equal(x1[:4], x2[:4])
    assert len([w for w in rec if "load cell" in str(w.message)]) == 1
    assert np.all(np.abs(x1[:4]) <= params.limits.torque_max)
