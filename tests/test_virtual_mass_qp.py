"""VirtualMassQP: eq. 21 and the QP of eqs. 22-27; fast path vs rebuilt."""

import numpy as np
import pytest

from exo_drake.control.blocks.stance_dynamics import compute_tick_dynamics
from exo_drake.control.blocks.qp_formulation import VirtualMassQpSolver
from exo_drake.control.blocks.qp_problem import (QpConfig, QpStatus,
                                                 acceleration_bounds,
                                                 build_problem,
                                                 desired_acceleration,
                                                 relax_speed_box, safe_command,
                                                 torque_limit)
from exo_drake.control.blocks.virtual_mass_qp import VirtualMassQP
from exo_drake.reference.virtual_mass_qp import RebuiltSolver, solve_rebuilt
from exo_drake.ports import Fault, GaitState
from conftest import random_posture

FL, LS, RS, DS = (GaitState.FLIGHT, GaitState.LEFT_STANCE,
                  GaitState.RIGHT_STANCE, GaitState.DOUBLE_STANCE)
TOL = 1e-6  # OSQP eps_abs = eps_rel = 1e-6, polished


@pytest.fixture(scope="module")
def qp(params):
    return VirtualMassQP(params)


@pytest.fixture(scope="module")
def cfg(params):
    return QpConfig.from_params(params)


def tick(wbd, q, v, state, alpha=0.5):
    return compute_tick_dynamics(wbd, q, v, float(state), alpha)


def random_case(rng, params, wbd, *, tau_scale=10.0, v_scale=0.8):
    q = random_posture(rng, params)[0]
    v = rng.normal(size=5) * v_scale
    state = GaitState(int(rng.integers(0, 4)))
    d = tick(wbd, q, v, state, float(rng.uniform()))
    tau_int = rng.normal(size=5) * tau_scale
    tau_des = rng.normal(size=5) * 2.0
    tau_f = rng.normal(size=4) * 3.0
    return d, tau_int, tau_des, v, tau_f


def problem_of(case, cfg):
    d, tau_int, tau_des, v, tau_f = case
    c = d.current
    return build_problem(c.M, c.b, c.g, d.gait_state, tau_int, tau_des, v,
                         tau_f, cfg)


def test_limits_and_virtual_masses(cfg, params):
    # Eq. 26: P_max / |q̇| = 100 W / 2 rad/s = 50 Nm; q̇ -> 0 gives τ_max.
    np.testing.assert_allclose(torque_limit([0.0, 2.0, -2.0, 1.0], 80, 100),
                               [80.0, 50.0, 50.0, 80.0])
    # Eq. 27 at q̇ = 1 rad/s: (±3 − 1) / 0.003.
    lo, hi = acceleration_bounds([1.0], 3.0, 0.003)
    assert lo[0] == pytest.approx(-4000.0 / 3) and hi[0] == pytest.approx(
        2000.0 / 3)
    # Table IV diagonals [backpack, thigh, shank, thigh, shank].
    np.testing.assert_allclose(cfg.m_virt(LS), [2.0, 0.7, 0.5, 0.7, 0.5])
    np.testing.assert_allclose(cfg.m_virt(RS), [2.0, 0.7, 0.5, 0.7, 0.5])
    np.testing.assert_allclose(cfg.m_virt(DS), [3.5, 1.2, 0.87, 1.2, 0.87])
    np.testing.assert_allclose(cfg.m_virt(FL), cfg.m_virt(DS))
    # Eq. 21: 1.4 Nm on a 0.7 kg m^2 thigh -> 2 rad/s^2.
    np.testing.assert_allclose(
        desired_acceleration([2, 1.4, 0, 0, 0], [0, 0, 0, 0, 0.5],
                             cfg.m_virt(LS)), [1.0, 2.0, 0.0, 0.0, -1.0])
    assert cfg.rotor_inertia == pytest.approx(1.246e-4 * 122.5 ** 2)


def test_equality_rows(wbd, params, cfg, rng):
    d, tau_int, tau_des, v, tau_f = random_case(rng, params, wbd)
    p = problem_of((d, tau_int, tau_des, v, tau_f), cfg)
    c = d.current
    # A = [M + I_r (joints), −Sᵀ]; b = −b − g + τ_int − Sᵀ τ_fc (friction
    # compensation enters with the physical sign, module docstring).
    M_rot = c.M + np.diag([0.0] + [cfg.rotor_inertia] * 4)
    np.testing.assert_allclose(p.A_eq[:, :5], M_rot, atol=1e-14)
    np.testing.assert_allclose(p.A_eq[:, 5:], -np.vstack([np.zeros(4),
                                                          np.eye(4)]))
    np.testing.assert_allclose(p.b_eq, -c.b - c.g + tau_int
                               - np.r_[0.0, tau_f], atol=1e-12)
    no_rot = QpConfig.from_params(params, include_rotor_inertia=False)
    p2 = problem_of((d, tau_int, tau_des, v, tau_f), no_rot)
    np.testing.assert_allclose(p2.A_eq[:, :5], c.M, atol=1e-14)


def assert_feasible(p, x, tol=TOL):
    scale = 1.0 + np.abs(p.b_eq).max()
    assert np.abs(p.A_eq @ x - p.b_eq).max() < tol * 10 * scale  # eq. 24
    tau, qdd = x[5:], x[1:5]
    assert (np.abs(tau) <= p.tau_lim + tol).all()               # eqs. 25-26
    assert (qdd >= p.qdd_lo - tol * 1e3).all()                  # eq. 27
    assert (qdd <= p.qdd_hi + tol * 1e3).all()


def test_random_feasible_states_fast_drake_rebuilt_agree(wbd, params, cfg,
                                                         rng):
    fast = VirtualMassQpSolver(solver="osqp")
    drake = VirtualMassQpSolver(solver="drake")
    for _ in range(25):
        p = problem_of(random_case(rng, params, wbd), cfg)
        fast.update(p)
        drake.update(p)
        a, b, ref = fast.solve(), drake.solve(), solve_rebuilt(p)
        for sol in (a, b, ref):
            assert sol.status == QpStatus.SOLVED
            assert_feasible(p, sol.x)
        # The warm-started workspace and the updated program give the
        # rebuilt program's solution.
        np.testing.assert_allclose(a.x, ref.x, atol=1e-5, rtol=1e-6)
        np.testing.assert_allclose(b.x, ref.x, atol=1e-5, rtol=1e-6)


def test_workspace_is_the_program_with_tau_eliminated(wbd, params, cfg, rng):
    pytest.importorskip("osqp")  # the persistent workspace needs it
    s = VirtualMassQpSolver(solver="osqp")
    assert s.solver == "osqp"
    p = problem_of(random_case(rng, params, wbd), cfg)
    s.update(p)
    s.solve()
    ws, bd = s.workspace_data(), s.binding_data()
    A, l, u = bd["A"], bd["l"], bd["u"]
    # The program (x = [q̈, τ]): rows 0-4 eq. 24, 5-8 the q̈ box, 9-12 the
    # τ box. Row 0 has no τ (backpack unactuated): it stays, as l = u = β.
    np.testing.assert_array_equal(A[0, 5:], 0.0)
    np.testing.assert_allclose(ws["A"][0], A[0, :5], atol=1e-14)
    assert ws["l"][0] == ws["u"][0] == pytest.approx(l[0], abs=1e-12)
    # Rows 1-4 read A_q q̈ − τ = b, i.e. τ = A_q q̈ − b: the τ box becomes
    # b + l_τ <= A_q q̈ <= b + u_τ on the same A_q.
    np.testing.assert_allclose(A[1:5, 5:], -np.eye(4))
    np.testing.assert_allclose(ws["A"][5:9], A[1:5, :5], atol=1e-14)
    np.testing.assert_allclose(ws["l"][5:9], l[1:5] + l[9:13], atol=1e-12)
    np.testing.assert_allclose(ws["u"][5:9], u[1:5] + u[9:13], atol=1e-12)
    # The q̈ box is copied, and the cost is the program's (linear term on q̈).
    np.testing.assert_allclose(ws["A"][1:5], A[5:9, :5])
    np.testing.assert_allclose(ws["l"][1:5], l[5:9])
    np.testing.assert_allclose(ws["u"][1:5], u[5:9])
    np.testing.assert_allclose(ws["q"], bd["q"][:5], atol=1e-12)
    Q = s.prog.quadratic_costs()[0].evaluator().Q()
    np.testing.assert_allclose(ws["P"], Q)


def test_closed_form_path_is_the_qp_solution_when_no_limit_binds(
        wbd, params, cfg):
    # Standing, small interaction torque: no limit is active, so the
    # minimiser on the backpack row alone is the solution; Drake's solver on
    # the full program finds the same point to its tolerance.
    q = np.array([0.02, 0.1, -0.15, 0.05, -0.1])
    v = np.array([0.0, 0.05, -0.02, 0.0, 0.01])
    d = tick(wbd, q, v, DS, 0.55)
    p = build_problem(d.current.M, d.current.b, d.current.g, DS,
                      np.array([1.0, 2.0, -1.0, 0.5, 0.3]), np.zeros(5), v,
                      np.full(4, 0.5), cfg)
    s = VirtualMassQpSolver(solver="osqp")
    s.update(p)
    sol = s.solve()
    assert s.last_path == "closed_form" and sol.iterations == 0
    ref = solve_rebuilt(p)
    np.testing.assert_allclose(sol.x, ref.x, atol=1e-6)
    assert_feasible(p, sol.x, tol=1e-12)  # eq. 24 to rounding


def unconstrained(p):
    """min ‖q̈ − q̈*‖² s.t. eq. 24 only (τ free): project q̈* on row 0."""
    a0 = p.A_eq[0, :5]
    qdd = p.qdd_star + a0 * (p.b_eq[0] - a0 @ p.qdd_star) / (a0 @ a0)
    tau = p.A_eq[1:, :5] @ qdd - p.b_eq[1:]
    return qdd, tau


def test_torque_limit_is_active_when_unconstrained_optimum_violates_it(
        wbd, params, qp):
    q = np.array([0.0, 0.3, -0.3, -0.1, -0.2])
    v = np.zeros(5)
    d = tick(wbd, q, v, LS)
    tau_int = np.array([0.0, 60.0, 0.0, 0.0, 0.0])  # user pushes the hip
    p = build_problem(d.current.M, d.current.b, d.current.g, LS, tau_int,
                      np.zeros(5), v, np.zeros(4), qp.config)
    _, tau_free = unconstrained(p)
    # q̈* = 60/0.7 = 86 rad/s² through ~2.4 kg m² of hip inertia: > 80 Nm.
    assert tau_free[0] > 80.0
    tau, qdd, qdd_star, status, fault = qp.compute(d, tau_int, np.zeros(5), v,
                                                   np.zeros(4), int(LS))
    assert status == QpStatus.SOLVED and fault == 0
    assert tau[0] == pytest.approx(80.0, abs=1e-6)
    assert_feasible(p, np.r_[qdd, tau])


def test_power_and_velocity_limits_are_active(wbd, params, qp):
    q = np.array([0.0, 0.3, -0.3, -0.1, -0.2])
    v = np.array([0.0, 2.0, 0.0, 2.99, 0.0])
    d = tick(wbd, q, v, LS)
    tau_int = np.array([0.0, 60.0, 0.0, 5.0, 0.0])
    tau, qdd, _, status, _ = qp.compute(d, tau_int, np.zeros(5), v,
                                        np.zeros(4), int(LS))
    assert status == QpStatus.SOLVED
    # Eq. 26 at 2 rad/s: 100 W / 2 rad/s = 50 Nm.
    assert tau[0] == pytest.approx(50.0, abs=1e-6)
    # Eq. 27: q̈* = 5/0.7 = 7.1 rad/s² > (3 − 2.99)/0.003 = 3.33 rad/s².
    assert qdd[3] == pytest.approx(0.01 / 0.003, abs=1e-4)


def test_infeasible_gives_safe_command_and_fault(wbd, params, qp):
    q = np.array([0.0, 0.3, -0.3, -0.1, -0.2])
    v = np.zeros(5)
    d = tick(wbd, q, v, LS)
    # 1e4 Nm required at the hip: |τ| <= 80 needs q̈_1 ≈ 4000 rad/s², but
    # eq. 27 allows only 3/0.003 = 1000 rad/s² -> no feasible point.
    tau_int = np.array([0.0, 1.0e4, 0.0, 0.0, 0.0])
    tau_f = np.array([1.0, -2.0, 0.5, 0.0])
    tau, qdd, _, status, fault = qp.compute(d, tau_int, np.zeros(5), v, tau_f,
                                            int(LS))
    assert status == QpStatus.INFEASIBLE
    assert fault & Fault.QP_FAILED
    # Gravity + friction compensation of the left-stance model, clipped.
    np.testing.assert_allclose(
        tau, np.clip(d.ls.g[1:] + tau_f, -80, 80), atol=1e-12)
    np.testing.assert_array_equal(qdd, np.zeros(5))
    ref = solve_rebuilt(build_problem(d.current.M, d.current.b, d.current.g,
                                      LS, tau_int, np.zeros(5), v, tau_f,
                                      qp.config))
    assert ref.status == QpStatus.INFEASIBLE
    # The next, feasible tick solves again (warm start was dropped).
    tau, *_, status, fault = qp.compute(d, np.zeros(5), np.zeros(5), v, tau_f,
                                        int(LS))
    assert status == QpStatus.SOLVED and fault == 0


def test_over_speed_joint_brakes_at_its_torque_limit(wbd, params, qp):
    """The left knee at 3.06 rad/s, beyond eq. 27's 3 rad/s, pushed on by
    200 Nm of interaction: eq. 27 asks q̈ <= (3 − 3.06)/0.003 = −20 rad/s²
    of a knee held by eq. 26 to 100 W / 3.06 rad/s = 32.68 Nm, which cannot
    brake that hard -> the QP of eqs. 22-27 is infeasible. The tick then
    solves it with the knee braking as hard as the limits allow: SOLVED,
    ``SPEED_LIMITED`` (not ``QP_FAILED``), the knee torque at −32.68 Nm
    (braking against q̇ > 0), the other joints within their own boxes."""
    q = np.array([0.0, 0.3, -0.6, -0.1, -0.2])
    v = np.array([0.0, 0.5, 3.06, -0.5, 0.0])
    d = tick(wbd, q, v, LS)
    tau_int = np.array([0.0, 0.0, 200.0, 0.0, 0.0])
    tau_f = np.zeros(4)
    p = build_problem(d.current.M, d.current.b, d.current.g, LS, tau_int,
                      np.zeros(5), v, tau_f, qp.config)
    assert p.qdd_hi[1] == pytest.approx(-20.0)
    assert solve_rebuilt(p).status == QpStatus.INFEASIBLE
    tau, qdd, _, status, fault = qp.compute(d, tau_int, np.zeros(5), v,
                                            tau_f, int(LS))
    assert status == QpStatus.SOLVED
    assert fault == Fault.SPEED_LIMITED
    assert tau[1] == pytest.approx(-100.0 / 3.06, abs=1e-4)
    # The person's 200 Nm still wins: q̈ stays above eq. 27's −20 rad/s²
    # (that is why the box was infeasible), with all the braking allowed.
    assert qdd[2] > -20.0
    lim = torque_limit(v[1:], 80.0, 100.0)
    assert (np.abs(tau) <= lim + 1e-9).all()
    other = [0, 2, 3]
    assert (qdd[1:][other] >= p.qdd_lo[other] - 1e-6).all()
    assert (qdd[1:][other] <= p.qdd_hi[other] + 1e-6).all()
    ref = solve_rebuilt(relax_speed_box(p))
    np.testing.assert_allclose(tau, ref.x[5:], atol=1e-4)


def test_relax_speed_box_only_for_joints_beyond_the_limit(cfg):
    """Boxes that contain q̈ = 0 (|q̇| <= q̇_max) are not the cause of an
    infeasibility: nothing to relax. A joint at −3.3 rad/s: lo =
    (−3 + 3.3)/0.003 = 100 rad/s² > 0, so its q̈* becomes 100 and its box
    is dropped."""
    M, z = np.eye(5), np.zeros(5)
    p = build_problem(M, z, z, LS, z, z, np.array([0, 1.0, 0, 0, 0]),
                      np.zeros(4), cfg)
    assert relax_speed_box(p) is None
    p = build_problem(M, z, z, LS, z, z, np.array([0, 1.0, -3.3, 0, 0]),
                      np.zeros(4), cfg)
    r = relax_speed_box(p)
    assert r.qdd_star[2] == pytest.approx(100.0)
    assert r.qdd_lo[1] <= -1e29 and r.qdd_hi[1] >= 1e29
    np.testing.assert_array_equal(r.qdd_lo[[0, 2, 3]], p.qdd_lo[[0, 2, 3]])
    np.testing.assert_array_equal(r.qdd_star[[0, 1, 3, 4]],
                                  p.qdd_star[[0, 1, 3, 4]])


def test_safe_command_is_clipped():
    # g[1:] + τ_fc = [101, −4, NaN→0 + 1, 0 + NaN→0], clipped to ±lim.
    tau = safe_command([0, 100.0, -5.0, np.nan, 0], [1, 1, 1, np.nan],
                       np.array([80.0, 80.0, 50.0, 80.0]))
    np.testing.assert_allclose(tau, [80.0, -4.0, 1.0, 0.0])


@pytest.mark.parametrize("which", ["tau_int", "tau_des", "v", "tau_f", "dyn"])
def test_invalid_input_gives_zero_torque(wbd, params, qp, which, rng):
    d, tau_int, tau_des, v, tau_f = random_case(rng, params, wbd)
    args = dict(tau_int=tau_int, tau_des=tau_des, v=v, tau_f=tau_f)
    if which == "dyn":
        d = tick(wbd, np.full(5, np.nan), v, LS)
    else:
        a = np.array(args[which], dtype=float)
        a[1] = np.nan
        args[which] = a
    tau, qdd, qdd_star, status, fault = qp.compute(d, prev_state=1, **args)
    np.testing.assert_array_equal(tau, np.zeros(4))
    assert status == QpStatus.INVALID_INPUT and fault == Fault.SENSOR_INVALID
    assert np.isfinite(qdd).all() and np.isfinite(qdd_star).all()


def test_property_never_beyond_limits_or_nan(wbd, params, qp, rng):
    """Random states incl. extremes (10x torques, velocities beyond q̇_max)
    and NaN entries: |τ_j| <= min(80, 100/|q̇_j|) and finite, always."""
    for i in range(150):
        d, tau_int, tau_des, v, tau_f = random_case(
            rng, params, wbd, tau_scale=float(rng.choice([5.0, 50.0, 500.0])),
            v_scale=float(rng.choice([0.5, 2.0, 4.0])))
        if i % 10 == 0:
            tau_int[rng.integers(0, 5)] = np.nan
        if i % 15 == 0:
            v[rng.integers(0, 5)] = np.inf
        tau, qdd, qdd_star, status, fault = qp.compute(d, tau_int, tau_des, v,
                                                       tau_f, 3)
        assert np.isfinite(tau).all()
        assert np.isfinite(qdd).all() and np.isfinite(qdd_star).all()
        lim = torque_limit(v[1:], 80.0, 100.0) if np.isfinite(v).all() else 0
        assert (np.abs(tau) <= np.minimum(80.0, lim) + 1e-9).all()


def test_warm_start_dropped_on_gait_switch_and_failure(wbd, params, rng):
    s = VirtualMassQP(params)
    calls = []
    orig = s.qp.reset_warm_start
    s.qp.reset_warm_start = lambda: (calls.append(1), orig())
    d, tau_int, tau_des, v, tau_f = random_case(rng, params, wbd)
    d = d._replace(gait_state=DS)
    s.compute(d, tau_int, tau_des, v, tau_f, int(DS))
    assert calls == []            # same state: warm start kept
    s.compute(d, tau_int, tau_des, v, tau_f, int(LS))
    assert calls == [1]           # switch LS -> DS
    s.compute(d, np.r_[0, 1e5, 0, 0, 0], tau_des, np.zeros(5), tau_f, int(DS))
    assert calls == [1, 1]        # infeasible solve


def test_warm_started_sequence_matches_rebuilt(wbd, params, cfg):
    s = VirtualMassQpSolver(solver="osqp")
    for k in range(30):
        t = k * params.control_period
        q = np.array([0.05, 0.3 * np.sin(4 * t), -0.3 - 0.2 * np.sin(4 * t),
                      -0.2 * np.sin(4 * t), -0.3])
        v = np.array([0.0, 1.2, -0.8, -0.8, 0.0]) * np.cos(4 * t)
        d = tick(wbd, q, v, DS, 0.5 + 0.3 * np.sin(t))
        tau_int = np.array([0, 5 * np.sin(3 * t), 3.0, -4.0, 2.0])
        p = build_problem(d.current.M, d.current.b, d.current.g, DS, tau_int,
                          np.zeros(5), v, np.full(4, 2.0), cfg)
        s.update(p)
        a = s.solve()
        np.testing.assert_allclose(a.x, solve_rebuilt(p).x, atol=1e-5)


@pytest.mark.parametrize("solver", ["osqp", "drake", "rebuilt"])
def test_leaf_system_update_and_outputs(wbd, params, rng, solver):
    s = VirtualMassQP(params, solver=RebuiltSolver() if solver == "rebuilt"
                      else solver)
    ctx = s.CreateDefaultContext()
    assert s.GetOutputPort("solver_status").Eval(ctx)[0] == QpStatus.NOT_RUN
    d, tau_int, tau_des, v, tau_f = random_case(rng, params, wbd)
    s.GetInputPort("dynamics").FixValue(ctx, d)
    for name, val in (("tau_int_estimate", tau_int),
                      ("tau_int_desired", tau_des), ("v", v),
                      ("tau_friction", tau_f)):
        s.GetInputPort(name).FixValue(ctx, val)
    ctx.SetDiscreteState(s.EvalUniquePeriodicDiscreteUpdate(ctx))
    tau = s.GetOutputPort("motor_torque").Eval(ctx)
    p = problem_of((d, tau_int, tau_des, v, tau_f), s.config)
    ref = solve_rebuilt(p)
    np.testing.assert_allclose(tau, ref.x[5:], atol=1e-5)
    np.testing.assert_allclose(s.GetOutputPort("qdd_command").Eval(ctx),
                               ref.x[:5], atol=1e-5)
    np.testing.assert_allclose(s.GetOutputPort("qdd_desired").Eval(ctx),
                               p.qdd_star, atol=1e-12)
    assert s.GetOutputPort("solver_status").Eval(ctx)[0] == QpStatus.SOLVED
    assert s.GetOutputPort("fault").Eval(ctx)[0] == 0.0


def test_bad_solver_name(params):
    with pytest.raises(ValueError, match="solver"):
        VirtualMassQP(params, solver="gurobi")
