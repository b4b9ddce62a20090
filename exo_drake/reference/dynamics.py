"""Reference evaluations of the controller's stance models (tests only).

:func:`stance_all_reference` (the two Drake stance plants, eq. 1) and
:func:`stance_all_flight` (one Drake flight plant projected through each
ankle constraint, :class:`FlightProjection`) hold the compiled per-tick path
:meth:`~exo_drake.dynamics.whole_body.WholeBodyDynamics.stance_all` to 1e-9
(tests/test_dynamics.py). Production code does not import this module.
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from exo_drake.dynamics.whole_body import (SIDES, StanceSet, WholeBodyDynamics,
                                           stance_set)
from exo_drake.dynamics.plant import JointModel, as_vector
from exo_drake.dynamics.kernels import project_stances


def stance_all_reference(wbd: WholeBodyDynamics, q, v) -> StanceSet:
    """:meth:`~exo_drake.dynamics.whole_body.WholeBodyDynamics.stance_all` computed
    with the two stance plants (eq. 1, Appendix B)."""
    q, v = as_vector(q, 5, "q"), as_vector(v, 5, "v")
    out = []
    for side in SIDES:
        m = wbd.stance_model(side)
        m.set_state(q, v)
        out.append((m.dynamics(), m.point_jacobian(*m.free_ankle)))
    (ls, J_r), (rs, J_l) = out
    return StanceSet(ls, rs, J_r, J_l)


def stance_all_flight(wbd: WholeBodyDynamics, q, v) -> StanceSet:
    """:meth:`~exo_drake.dynamics.whole_body.WholeBodyDynamics.stance_all` from ONE
    evaluation of the Drake flight plant, projected through each ankle
    constraint."""
    return FlightProjection(wbd.flight_model)(as_vector(q, 5, "q"),
                                              as_vector(v, 5, "v"))


class FlightProjection:
    """Both single-stance models (eq. 1) from one flight-plant evaluation.

    With the stance ankle of ``side`` fixed, the hip axis is
    ``h = ankle − r_side(θ)``, so ``q_fly = T q + const`` with
    ``T = [−J_side; I₅]`` (J_side: the 2x5 θ-columns of that ankle's flight
    Jacobian; ∂ankle/∂h = I). The constrained Lagrangian then gives

        M_s = Tᵀ M_f T,  g_s = Tᵀ g_f,  b_s = Tᵀ (b_f + M_f a),
        a = [−J̇_side v_fly; 0]  (the hip bias acceleration that keeps the
        ankle still: J q̈_fly + J̇ v_fly = 0, J T = 0),

    (tests/test_dynamics.py checks the identity numerically). One flight
    state serves BOTH sides: M_f, g_f and the ankle Jacobians do not depend
    on the hip position (translation invariance), and b_f and J̇ v_fly do not
    depend on the hip velocity -- adding a constant u to the hip velocity
    adds u to the velocity of every point (a Galilean boost), which changes
    no force, and J's hip columns are constant. So the flight plant is
    evaluated once at ``q_fly = [0, 0, q]``, ``v_fly = [0, 0, v]``: M_f,
    b_f, g_f, both ankle Jacobians and both ankle bias accelerations
    (``CalcBiasTranslationalAcceleration``), 7 plant queries ≈ 30 µs instead
    of two stance plants ≈ 170 µs. The free-ankle Jacobians follow from the
    same Jacobians: the right ankle relative to the (fixed) left one is
    r_R(θ) − r_L(θ), so J_r,ls = J_R − J_L and J_l,rs = J_L − J_R.
    """

    def __init__(self, model: JointModel):
        pl = model.plant
        self.plant, self.context = pl, model.context
        self.world = pl.world_frame()
        # The flight plant's Drake coordinates are q_fly itself (P = I:
        # base x, z, θ, then the joints in the order they were added).
        if not np.array_equal(model.P, np.eye(7)):
            raise AssertionError("flight plant: Drake coordinate order "
                                 "differs from q_fly (P != I)")
        self.ankles = [(frame, np.asarray(pt, dtype=float).reshape(3, 1))
                       for frame, pt in (model.ankles[s] for s in SIDES)]
        self.x = np.zeros(14)           # [q_fly, v_fly] with the hip at 0
        self.kV = JacobianWrtVariable.kV

    def __call__(self, q: np.ndarray, v: np.ndarray) -> StanceSet:
        pl, ctx, W, kV = self.plant, self.context, self.world, self.kV
        x = self.x
        x[2:7] = q
        x[9:14] = v
        pl.SetPositionsAndVelocities(ctx, x)
        (fl, pt_l), (fr, pt_r) = self.ankles
        S, Jr = project_stances(
            pl.CalcMassMatrix(ctx), pl.CalcBiasTerm(ctx),
            pl.CalcGravityGeneralizedForces(ctx),
            pl.CalcJacobianTranslationalVelocity(ctx, kV, fl, pt_l, W, W),
            pl.CalcJacobianTranslationalVelocity(ctx, kV, fr, pt_r, W, W),
            pl.CalcBiasTranslationalAcceleration(ctx, kV, fl, pt_l, W, W),
            pl.CalcBiasTranslationalAcceleration(ctx, kV, fr, pt_r, W, W))
        return stance_set(S, Jr)
