"""Whole-body (WECC) and simplified (double-pendulum) dynamics on Drake.

Every model here is a Drake ``MultibodyPlant`` built from the link inertials
of :mod:`exo_drake.model` (feet lumped into the shanks, Appendix B); M, b and
g come from ``CalcMassMatrix``, ``CalcBiasTerm`` and
``CalcGravityGeneralizedForces`` -- nothing is hand-typed.

Sign convention (paper): ``M q̈ + b + g = Sᵀ τ_joint + τ_int`` with
``g = -CalcGravityGeneralizedForces`` and ``b = CalcBiasTerm``.

Coordinates ``q = [θ0, θ1, θ2, θ3, θ4]`` = [backpack, LH, LK, RH, RK].
Single stance (eq. 1) is a plant rooted at the stance ankle, hinged to the
world. Its Drake joint coordinates ``p`` are a constant linear map of q,
``p = P q`` (stance shank absolute angle, reversed knee, reversed hip, swing
hip, swing knee), so ``M_q = Pᵀ M_p P``, ``b_q = Pᵀ b_p``, ``g_q = Pᵀ g_p``.
Flight (eq. 9) is a plant with a PlanarJoint at the hip axis.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (FixedOffsetFrame, JacobianWrtVariable,
                                    PlanarJoint, RevoluteJoint,
                                    RotationalInertia, SpatialInertia)

from exo_drake._jit import (C1, C2, C3, F8, I1, R1, R2, Tuple, core,
                            kernel)
from exo_drake.model import PlanarInertial, link_inertials
from exo_drake.params import ExoParams

AXIS = np.array([0.0, -1.0, 0.0])  # every joint: positive swings a leg forward
SIDES = ("left", "right")


class Dynamics(NamedTuple):
    """``M q̈ + b + g`` terms of one model (paper sign convention)."""

    M: np.ndarray
    b: np.ndarray
    g: np.ndarray


class StanceSet(NamedTuple):
    """Everything one controller tick needs, computed once (eqs. 1, 16, 17)."""

    ls: Dynamics
    rs: Dynamics
    J_r_ls: np.ndarray  # 2x5 right-ankle Jacobian in the left-stance model
    J_l_rs: np.ndarray  # 2x5 left-ankle Jacobian in the right-stance model


def _spatial(p: PlanarInertial) -> SpatialInertia:
    return SpatialInertia.MakeFromCentralInertia(
        p.mass, [p.com_x, 0.0, p.com_z],
        RotationalInertia(p.inertia, p.inertia, p.inertia))


def _frame(plant: MultibodyPlant, name: str, parent, z: float = 0.0):
    return plant.AddFrame(FixedOffsetFrame(
        name, parent, RigidTransform([0.0, 0.0, z])))


def _vec(x, n: int, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float).reshape(-1)
    if a.shape != (n,):
        raise ValueError(f"{name}: expected {n} values, got shape {np.shape(x)}")
    return a


def _side(side: str) -> str:
    if side not in SIDES:
        raise ValueError(f"side: must be 'left' or 'right', got {side!r}")
    return side


class _Model:
    """A finalized planar plant with a cached context and a fixed q -> p map."""

    def __init__(self, plant: MultibodyPlant, P: np.ndarray,
                 offset: np.ndarray | None = None):
        self.plant = plant
        self.context = plant.CreateDefaultContext()
        self.P = P
        self.offset = np.zeros(P.shape[0]) if offset is None else offset

    def set_state(self, q: np.ndarray, v: np.ndarray) -> None:
        self.plant.SetPositions(self.context, self.P @ q + self.offset)
        self.plant.SetVelocities(self.context, self.P @ v)

    def dynamics(self) -> Dynamics:
        pl, ctx, P = self.plant, self.context, self.P
        M = P.T @ pl.CalcMassMatrix(ctx) @ P
        b = P.T @ pl.CalcBiasTerm(ctx)
        g = -(P.T @ pl.CalcGravityGeneralizedForces(ctx))
        return Dynamics(0.5 * (M + M.T), b, g)

    def point_jacobian(self, frame, point) -> np.ndarray:
        """2 x nq Jacobian of [x, z] of ``point`` (in ``frame``) w.r.t. q̇."""
        pl = self.plant
        J = pl.CalcJacobianTranslationalVelocity(
            self.context, JacobianWrtVariable.kV, frame, np.asarray(point),
            pl.world_frame(), pl.world_frame())
        return J[[0, 2], :] @ self.P

    def point_position(self, frame, point) -> np.ndarray:
        pl = self.plant
        p = pl.CalcPointsPositions(self.context, frame, np.asarray(point),
                                   pl.world_frame())
        return p[[0, 2], 0]


def _P_from_joints(plant: MultibodyPlant, rows: dict[str, list[float]]) -> np.ndarray:
    """Rows of the q -> p map keyed by joint name (one position each)."""
    n = plant.num_positions()
    width = len(next(iter(rows.values())))
    P = np.zeros((n, width))
    for name, row in rows.items():
        P[plant.GetJointByName(name).position_start(), :] = row
    return P


class WholeBodyDynamics:
    """The WECC model: flight (eq. 9), left/right stance (eq. 1), double
    stance by GRF-ratio interpolation (eqs. 4-7), free-ankle Jacobians
    (eqs. 16-17). Each model owns a finalized plant and a cached context."""

    def __init__(self, params: ExoParams):
        self.params = params
        self._inertials = link_inertials(params)
        self._stance = {s: self._build_stance(s) for s in SIDES}
        self._flight = self._build_flight()
        self._from_flight = _StanceFromFlight(self._flight)
        self._compiled = _CompiledPlanar(self._inertials, params,
                                         self._flight.plant)
        ss = self.stance_all(np.zeros(5), np.zeros(5))  # compile / load
        blend(0.5, ss.ls, ss.rs)
        ia = params.drive.apparent_inertia
        self._rotor = np.diag([0.0, ia, ia, ia, ia])

    # -- construction ------------------------------------------------------
    def _add_leg_bodies(self, plant, side):
        ine = self._inertials
        thigh = plant.AddRigidBody(f"{side}_thigh", _spatial(ine["thigh"]))
        shank = plant.AddRigidBody(f"{side}_shank", _spatial(ine["shank_foot"]))
        return thigh, shank

    def _build_stance(self, side: str) -> _Model:
        g = self.params.geometry
        lt, ls = g.thigh_length, g.shank_length
        other = "right" if side == "left" else "left"
        plant = MultibodyPlant(0.0)
        backpack = plant.AddRigidBody("backpack",
                                      _spatial(self._inertials["backpack"]))
        st_thigh, st_shank = self._add_leg_bodies(plant, side)
        sw_thigh, sw_shank = self._add_leg_bodies(plant, other)
        st_ankle = _frame(plant, "stance_ankle", st_shank.body_frame(), -ls)
        st_knee_on_thigh = _frame(plant, "stance_knee", st_thigh.body_frame(), -lt)
        sw_knee = _frame(plant, "swing_knee", sw_thigh.body_frame(), -lt)
        plant.AddJoint(RevoluteJoint("ankle", plant.world_frame(), st_ankle, AXIS))
        plant.AddJoint(RevoluteJoint("knee_rev", st_shank.body_frame(),
                                     st_knee_on_thigh, AXIS))
        plant.AddJoint(RevoluteJoint("hip_rev", st_thigh.body_frame(),
                                     backpack.body_frame(), AXIS))
        plant.AddJoint(RevoluteJoint("swing_hip", backpack.body_frame(),
                                     sw_thigh.body_frame(), AXIS))
        plant.AddJoint(RevoluteJoint("swing_knee", sw_knee,
                                     sw_shank.body_frame(), AXIS))
        plant.Finalize()
        # q = [θ0, LH, LK, RH, RK]; stance hip/knee columns depend on side.
        h, k = (1, 2) if side == "left" else (3, 4)
        sh, sk = (3, 4) if side == "left" else (1, 2)

        def row(**cols):
            r = [0.0] * 5
            for c, val in cols.items():
                r[int(c[1:])] = val
            return r

        P = _P_from_joints(plant, {
            "ankle": row(c0=1.0, **{f"c{h}": 1.0, f"c{k}": 1.0}),
            "knee_rev": row(**{f"c{k}": -1.0}),
            "hip_rev": row(**{f"c{h}": -1.0}),
            "swing_hip": row(**{f"c{sh}": 1.0}),
            "swing_knee": row(**{f"c{sk}": 1.0}),
        })
        model = _Model(plant, P)
        model.free_ankle = (sw_shank.body_frame(), [0.0, 0.0, -ls])
        model.bodies = {"backpack": backpack, "stance_thigh": st_thigh,
                        "stance_shank": st_shank, "swing_thigh": sw_thigh,
                        "swing_shank": sw_shank}
        return model

    def _build_flight(self) -> _Model:
        lt = self.params.geometry.thigh_length
        plant = MultibodyPlant(0.0)
        backpack = plant.AddRigidBody("backpack",
                                      _spatial(self._inertials["backpack"]))
        to_plane = RigidTransform(RollPitchYaw(np.pi / 2, 0.0, 0.0), np.zeros(3))
        F = plant.AddFrame(FixedOffsetFrame("plane_world", plant.world_frame(),
                                            to_plane))
        M = plant.AddFrame(FixedOffsetFrame("plane_backpack",
                                            backpack.body_frame(), to_plane))
        plant.AddJoint(PlanarJoint("base", F, M, np.zeros(3)))
        ankles = {}
        for side in SIDES:
            thigh, shank = self._add_leg_bodies(plant, side)
            knee = _frame(plant, f"{side}_knee_frame", thigh.body_frame(), -lt)
            plant.AddJoint(RevoluteJoint(f"{side}_hip", backpack.body_frame(),
                                         thigh.body_frame(), AXIS))
            plant.AddJoint(RevoluteJoint(f"{side}_knee", knee,
                                         shank.body_frame(), AXIS))
            ankles[side] = (shank.body_frame(),
                            [0.0, 0.0, -self.params.geometry.shank_length])
        plant.Finalize()
        base = plant.GetJointByName("base")
        P = np.zeros((7, 7))
        s = base.position_start()
        P[s:s + 3, 0:3] = np.eye(3)
        for j, name in enumerate(("left_hip", "left_knee", "right_hip",
                                  "right_knee")):
            P[plant.GetJointByName(name).position_start(), 3 + j] = 1.0
        model = _Model(plant, P)
        model.ankles = ankles
        return model

    # -- public API ----------------------------------------------------------
    def flight(self, q_fly, v_fly) -> Dynamics:
        """Eq. 9 for ``q_fly = [x0, z0, θ0, θ1..θ4]`` (hip axis position)."""
        m = self._flight
        m.set_state(_vec(q_fly, 7, "q_fly"), _vec(v_fly, 7, "v_fly"))
        return m.dynamics()

    def flight_ankle_jacobian(self, side: str, q_fly) -> np.ndarray:
        """2x7 Jacobian of the ``side`` ankle [x, z] in the flight model."""
        m = self._flight
        m.set_state(_vec(q_fly, 7, "q_fly"), np.zeros(7))
        return m.point_jacobian(*m.ankles[_side(side)])

    def ankle_position(self, side: str, q) -> np.ndarray:
        """[x, z] of the ``side`` ankle relative to the hip axis."""
        m = self._flight
        m.set_state(np.r_[0.0, 0.0, _vec(q, 5, "q")], np.zeros(7))
        return m.point_position(*m.ankles[_side(side)])

    def stance(self, side: str, q, v) -> Dynamics:
        """Eq. 1: the ``side`` ankle hinged to the ground (Appendix B)."""
        m = self._stance[_side(side)]
        m.set_state(_vec(q, 5, "q"), _vec(v, 5, "v"))
        return m.dynamics()

    def double_stance(self, alpha: float, q, v) -> Dynamics:
        """Eqs. 5-7: ``α X_ls + (1 - α) X_rs``; α = 1 is left stance."""
        if not np.isfinite(alpha) or not 0.0 <= alpha <= 1.0:
            raise ValueError(f"alpha: must be in [0, 1], got {alpha}")
        ls, rs = self.stance("left", q, v), self.stance("right", q, v)
        return blend(alpha, ls, rs)

    def free_ankle_jacobian(self, side: str, q) -> np.ndarray:
        """2x5 Jacobian of the other ankle's [x, z] in the ``side``-stance
        model (J_r in eq. 16 for side="left", J_l in eq. 17 for "right")."""
        m = self._stance[_side(side)]
        m.set_state(_vec(q, 5, "q"), np.zeros(5))
        return m.point_jacobian(*m.free_ankle)

    def stance_all(self, q, v) -> StanceSet:
        """Both stance models and both free-ankle Jacobians at one state --
        the per-tick fast path: the flight model's M, b, g, ankle Jacobians
        and ankle bias accelerations by a compiled planar recursion over
        the same links (:class:`_CompiledPlanar`), projected through each
        ankle constraint (:class:`_StanceFromFlight`). Equal to
        :meth:`stance_all_flight` (one Drake flight-plant evaluation) and
        :meth:`stance_all_reference` (the two Drake stance plants) to
        rounding, tested to 1e-9."""
        return self._compiled(_vec(q, 5, "q"), _vec(v, 5, "v"))

    def stance_all_flight(self, q, v) -> StanceSet:
        """:meth:`stance_all` from ONE evaluation of the Drake flight plant
        (M, b, g, both ankle Jacobians and bias accelerations), projected
        through each ankle constraint (:class:`_StanceFromFlight`)."""
        return self._from_flight(_vec(q, 5, "q"), _vec(v, 5, "v"))

    def stance_all_reference(self, q, v) -> StanceSet:
        """:meth:`stance_all` computed with the two stance plants (eq. 1,
        Appendix B) -- the straightforward reference of the fast path."""
        q, v = _vec(q, 5, "q"), _vec(v, 5, "v")
        out = []
        for side in SIDES:
            m = self._stance[side]
            m.set_state(q, v)
            out.append((m.dynamics(), m.point_jacobian(*m.free_ankle)))
        (ls, J_r), (rs, J_l) = out
        return StanceSet(ls, rs, J_r, J_l)

    def rotor_inertia_matrix(self) -> np.ndarray:
        """diag(0, Ia, Ia, Ia, Ia): apparent rotor inertia on the joints
        (Table II, 1.87 kg m^2) that the motors must also accelerate."""
        return self._rotor.copy()

    def stance_model(self, side: str) -> _Model:
        """The underlying plant/context of a stance model (tests, analysis)."""
        return self._stance[_side(side)]

    @property
    def flight_model(self) -> _Model:
        return self._flight



class _StanceFromFlight:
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

    def __init__(self, model: _Model):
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
        S, Jr = _project_stances(
            pl.CalcMassMatrix(ctx), pl.CalcBiasTerm(ctx),
            pl.CalcGravityGeneralizedForces(ctx),
            pl.CalcJacobianTranslationalVelocity(ctx, kV, fl, pt_l, W, W),
            pl.CalcJacobianTranslationalVelocity(ctx, kV, fr, pt_r, W, W),
            pl.CalcBiasTranslationalAcceleration(ctx, kV, fl, pt_l, W, W),
            pl.CalcBiasTranslationalAcceleration(ctx, kV, fr, pt_r, W, W))
        return StanceSet(Dynamics(S[0, :25].reshape(5, 5), S[0, 25:30],
                                  S[0, 30:]),
                         Dynamics(S[1, :25].reshape(5, 5), S[1, 25:30],
                                  S[1, 30:]), Jr[0], Jr[1])


@core
def _project_core(M, b, tau_g, J_L, J_R, a_L, a_R):
    """The projections of :class:`_StanceFromFlight` for both sides.

    Inputs in flight (Drake = q_fly) coordinates: M_f, b_f, τ_g =
    CalcGravityGeneralizedForces (= −g_f), the 3x7 ankle Jacobians and the
    3x1 ankle bias accelerations (rows x, y, z; y unused). With J the
    θ-columns of the [x, z] rows and T = [−J; I]:

        (M_f T)[r, j] = M[r, 2+j] − M[r, 0] J[0, j] − M[r, 1] J[1, j]
        M_s = Tᵀ (M_f T),  b_s = Tᵀ (b_f + M_f a),  a = [−J̇v; 0],
        g_s = Tᵀ g_f = −Tᵀ τ_g

    Returns S (2, 35): per side (0 = left stance) [M_s row-major (25),
    b_s (5), g_s (5)], M_s symmetrised; and J (2, 2, 5): [J_R − J_L,
    J_L − J_R] (the free-ankle Jacobians J_r,ls and J_l,rs).
    """
    S = np.empty((2, 35))
    Jfree = np.empty((2, 2, 5))
    MT = np.empty((7, 5))
    rhs = np.empty(7)
    Ms = np.empty((5, 5))
    for s in range(2):
        J = J_L if s == 0 else J_R
        a = a_L if s == 0 else a_R
        for r in range(7):
            for j in range(5):
                MT[r, j] = (M[r, 2 + j] - M[r, 0] * J[0, 2 + j]
                            - M[r, 1] * J[2, 2 + j])
            rhs[r] = b[r] - M[r, 0] * a[0, 0] - M[r, 1] * a[2, 0]
        for i in range(5):
            jx, jz = J[0, 2 + i], J[2, 2 + i]
            for j in range(5):
                Ms[i, j] = MT[2 + i, j] - jx * MT[0, j] - jz * MT[1, j]
            S[s, 25 + i] = rhs[2 + i] - jx * rhs[0] - jz * rhs[1]
            S[s, 30 + i] = -(tau_g[2 + i] - jx * tau_g[0] - jz * tau_g[1])
        for i in range(5):
            for j in range(5):
                S[s, 5 * i + j] = 0.5 * (Ms[i, j] + Ms[j, i])
    for j in range(5):
        Jfree[0, 0, j] = J_R[0, 2 + j] - J_L[0, 2 + j]
        Jfree[0, 1, j] = J_R[2, 2 + j] - J_L[2, 2 + j]
        Jfree[1, 0, j] = -Jfree[0, 0, j]
        Jfree[1, 1, j] = -Jfree[0, 1, j]
    return S, Jfree


@kernel(Tuple((C2, C3))(R2, R1, R1, R2, R2, R2, R2))
def _project_stances(M, b, tau_g, J_L, J_R, a_L, a_R):
    """Kernel of :func:`_project_core` (the Drake flight-plant path)."""
    return _project_core(M, b, tau_g, J_L, J_R, a_L, a_R)


class _CompiledPlanar:
    """The flight model (eq. 9) of the 5 links evaluated by a compiled
    planar recursion, then projected to both stance models exactly like
    :class:`_StanceFromFlight` -- one numba call per tick instead of eight
    Drake queries (each Drake query costs 5-10 µs of binding overhead on
    the bench machine, more than the whole arithmetic).

    The links, masses, CoMs, inertias and joint locations are the ones the
    Drake flight plant is built from (``link_inertials(params)``, the
    geometry), and gravity is read from that plant. In the sagittal plane
    (world x, z) every joint turns about −y, i.e. counter-clockwise in
    (x, z): R(φ) = [[cos φ, −sin φ], [sin φ, cos φ]]; absolute angles add
    down the tree. For a point p of body b, the Jacobian columns are I₂
    for the hip and perp(p − o_k) = (−(p − o_k)_z, (p − o_k)_x) for each
    rotation k on the path from the backpack to b (o_k: that joint's
    position); with q̈ = 0 its acceleration is −Σ_k ω_k² s_k (s_k: the
    segment of the path carried by body k, ω_k its absolute rate). Then
    M = Σ m Jcᵀ Jc + I eᵀ e, b = Σ m Jcᵀ (J̇c v), τ_g = −Σ m g Jc,z (planar:
    no ω × Iω term, J̇_ω = 0). Tested against the Drake plants.
    """

    def __init__(self, inertials: dict, params: ExoParams,
                 flight_plant: MultibodyPlant):
        g = params.geometry
        lt, ls = g.thigh_length, g.shank_length
        # Bodies: backpack, left thigh, left shank, right thigh, right shank.
        ine = [inertials["backpack"], inertials["thigh"],
               inertials["shank_foot"], inertials["thigh"],
               inertials["shank_foot"]]
        self.parent = np.array([-1, 0, 1, 0, 3], dtype=np.int64)
        self.offset = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, -lt],
                                [0.0, 0.0], [0.0, -lt]])
        self.mass = np.array([p.mass for p in ine])
        self.com = np.array([[p.com_x, p.com_z] for p in ine])
        self.inertia = np.array([p.inertia for p in ine])
        self.ankle = np.array([[0.0, -ls], [0.0, -ls]])  # on bodies 2, 4
        gvec = flight_plant.gravity_field().gravity_vector()
        if abs(gvec[0]) > 0 or abs(gvec[1]) > 0:
            raise AssertionError("flight plant: gravity not along -z")
        self.g0 = float(-gvec[2])

    def flight_terms(self, q: np.ndarray, v: np.ndarray):
        """(M_f, b_f, τ_g, J_L, J_R, a_L, a_R) at q_fly = [0, 0, q],
        v_fly = [0, 0, v], in the Drake flight plant's formats (3x7
        Jacobians, 3x1 bias accelerations)."""
        return _planar_flight(q, v, self.parent, self.offset, self.mass,
                              self.com, self.inertia, self.ankle, self.g0)

    def __call__(self, q: np.ndarray, v: np.ndarray) -> StanceSet:
        S, Jr = _planar_stances(q, v, self.parent, self.offset, self.mass,
                                self.com, self.inertia, self.ankle, self.g0)
        return StanceSet(Dynamics(S[0, :25].reshape(5, 5), S[0, 25:30],
                                  S[0, 30:]),
                         Dynamics(S[1, :25].reshape(5, 5), S[1, 25:30],
                                  S[1, 30:]), Jr[0], Jr[1])


_PLANAR_SIG = (R1, R1, I1, R2, R1, R2, R1, R2, F8)


@core
def _point_terms(b, px, pz, parent, o, om, J, acc):
    """Jacobian (2x7, into J) and q̈ = 0 acceleration (into acc) of the
    point (px, pz) of body b (see :class:`_CompiledPlanar`)."""
    J[:, :] = 0.0
    J[0, 0] = 1.0
    J[1, 1] = 1.0
    acc[0] = 0.0
    acc[1] = 0.0
    tx, tz = px, pz          # end of the segment carried by body k
    k = b
    while k >= 0:
        dx, dz = px - o[k, 0], pz - o[k, 1]
        J[0, 2 + k] = -dz
        J[1, 2 + k] = dx
        w2 = om[k] * om[k]
        acc[0] -= w2 * (tx - o[k, 0])
        acc[1] -= w2 * (tz - o[k, 1])
        tx, tz = o[k, 0], o[k, 1]
        k = parent[k]


@core
def _planar_flight_core(q, v, parent, offset, mass, com, inertia, ankle, g0):
    """See :class:`_CompiledPlanar` (coordinate k of body b is 2 + b)."""
    nb = 5
    phi = np.empty(nb)
    om = np.empty(nb)
    o = np.zeros((nb, 2))
    for b in range(nb):
        p = parent[b]
        phi_p = phi[p] if p >= 0 else 0.0
        om_p = om[p] if p >= 0 else 0.0
        ox = o[p, 0] if p >= 0 else 0.0
        oz = o[p, 1] if p >= 0 else 0.0
        c, s = np.cos(phi_p), np.sin(phi_p)
        o[b, 0] = ox + c * offset[b, 0] - s * offset[b, 1]
        o[b, 1] = oz + s * offset[b, 0] + c * offset[b, 1]
        phi[b] = phi_p + q[b]
        om[b] = om_p + v[b]
    M = np.zeros((7, 7))
    bias = np.zeros(7)
    tau_g = np.zeros(7)
    J = np.zeros((2, 7))
    acc = np.zeros(2)
    e = np.zeros(7)
    for b in range(nb):
        c, s = np.cos(phi[b]), np.sin(phi[b])
        px = o[b, 0] + c * com[b, 0] - s * com[b, 1]
        pz = o[b, 1] + s * com[b, 0] + c * com[b, 1]
        _point_terms(b, px, pz, parent, o, om, J, acc)
        e[:] = 0.0
        k = b
        while k >= 0:
            e[2 + k] = 1.0
            k = parent[k]
        m, inert = mass[b], inertia[b]
        for i in range(7):
            for j in range(7):
                M[i, j] += m * (J[0, i] * J[0, j] + J[1, i] * J[1, j]) \
                    + inert * e[i] * e[j]
            bias[i] += m * (J[0, i] * acc[0] + J[1, i] * acc[1])
            tau_g[i] -= m * g0 * J[1, i]
    JJ = np.zeros((2, 3, 7))
    aa = np.zeros((2, 3, 1))
    for side in range(2):
        b = 2 + 2 * side
        c, s = np.cos(phi[b]), np.sin(phi[b])
        px = o[b, 0] + c * ankle[side, 0] - s * ankle[side, 1]
        pz = o[b, 1] + s * ankle[side, 0] + c * ankle[side, 1]
        _point_terms(b, px, pz, parent, o, om, J, acc)
        for j in range(7):
            JJ[side, 0, j] = J[0, j]
            JJ[side, 2, j] = J[1, j]
        aa[side, 0, 0] = acc[0]
        aa[side, 2, 0] = acc[1]
    return M, bias, tau_g, JJ[0].copy(), JJ[1].copy(), aa[0].copy(), \
        aa[1].copy()


@kernel(Tuple((C2, C1, C1, C2, C2, C2, C2))(*_PLANAR_SIG))
def _planar_flight(q, v, parent, offset, mass, com, inertia, ankle, g0):
    """Kernel of :func:`_planar_flight_core`."""
    return _planar_flight_core(q, v, parent, offset, mass, com, inertia,
                               ankle, g0)


@kernel(Tuple((C2, C3))(*_PLANAR_SIG))
def _planar_stances(q, v, parent, offset, mass, com, inertia, ankle, g0):
    """Both stance models from the compiled flight terms."""
    M, b, tau_g, J_L, J_R, a_L, a_R = _planar_flight_core(
        q, v, parent, offset, mass, com, inertia, ankle, g0)
    return _project_core(M, b, tau_g, J_L, J_R, a_L, a_R)

def blend(alpha: float, ls: Dynamics, rs: Dynamics) -> Dynamics:
    """Eqs. 5-7 interpolation of two stance models:
    ``α X_ls + (1 − α) X_rs`` for X in M, b, g (same shapes)."""
    a = float(alpha)
    return Dynamics(*_blend(a, ls.M, ls.b, ls.g, rs.M, rs.b, rs.g))


@core
def _blend_core(a, M1, b1, g1, M2, b2, g2):
    c = 1.0 - a
    n, m = M1.shape
    M = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            M[i, j] = a * M1[i, j] + c * M2[i, j]
    b = np.empty(b1.shape[0])
    g = np.empty(g1.shape[0])
    for i in range(b1.shape[0]):
        b[i] = a * b1[i] + c * b2[i]
    for i in range(g1.shape[0]):
        g[i] = a * g1[i] + c * g2[i]
    return M, b, g


@kernel(Tuple((C2, C1, C1))(F8, R2, R1, R1, R2, R1, R1))
def _blend(a, M1, b1, g1, M2, b2, g2):
    return _blend_core(a, M1, b1, g1, M2, b2, g2)


class SimplifiedDynamics:
    """Appendix A / eq. 10: each leg an independent double pendulum without
    the backpack; hip pinned in swing, ankle pinned in stance.

    ``q_leg = [hip, knee]``; the measured backpack pitch ``theta0`` sets the
    absolute link angles (as ``cos(q + θ_backpack)`` in the authors' code)
    and is held constant (its rate is not a coordinate)."""

    def __init__(self, params: ExoParams):
        self.params = params
        g = params.geometry
        ine = link_inertials(params)
        lt, ls = g.thigh_length, g.shank_length
        # Stance: world -> ankle -> shank(+foot) -> reversed knee -> thigh.
        plant = MultibodyPlant(0.0)
        thigh = plant.AddRigidBody("thigh", _spatial(ine["thigh"]))
        shank = plant.AddRigidBody("shank", _spatial(ine["shank_foot"]))
        plant.AddJoint(RevoluteJoint("ankle", plant.world_frame(),
                                     _frame(plant, "ankle_f", shank.body_frame(), -ls),
                                     AXIS))
        plant.AddJoint(RevoluteJoint("knee_rev", shank.body_frame(),
                                     _frame(plant, "knee_f", thigh.body_frame(), -lt),
                                     AXIS))
        plant.Finalize()
        P = _P_from_joints(plant, {"ankle": [1.0, 1.0], "knee_rev": [0.0, -1.0]})
        self._st = _Model(plant, P)
        self._st_offset = _P_from_joints(plant, {"ankle": [1.0], "knee_rev": [0.0]})
        # Swing: world -> hip -> thigh -> knee -> shank(+foot).
        plant = MultibodyPlant(0.0)
        thigh = plant.AddRigidBody("thigh", _spatial(ine["thigh"]))
        shank = plant.AddRigidBody("shank", _spatial(ine["shank_foot"]))
        plant.AddJoint(RevoluteJoint("hip", plant.world_frame(),
                                     thigh.body_frame(), AXIS))
        plant.AddJoint(RevoluteJoint("knee", _frame(plant, "knee_f",
                                                    thigh.body_frame(), -lt),
                                     shank.body_frame(), AXIS))
        plant.Finalize()
        self._sw = _Model(plant, _P_from_joints(plant, {"hip": [1.0, 0.0],
                                                        "knee": [0.0, 1.0]}))
        self._sw_offset = _P_from_joints(plant, {"hip": [1.0], "knee": [0.0]})

    def _eval(self, m: _Model, offset: np.ndarray, q_leg, v_leg,
              theta0: float) -> Dynamics:
        m.offset = offset[:, 0] * float(theta0)
        m.set_state(_vec(q_leg, 2, "q_leg"), _vec(v_leg, 2, "v_leg"))
        return m.dynamics()

    def stance(self, q_leg, v_leg, theta0: float = 0.0) -> Dynamics:
        """Stance leg: ankle pinned, shank then thigh above it (eq. 10, st)."""
        return self._eval(self._st, self._st_offset, q_leg, v_leg, theta0)

    def swing(self, q_leg, v_leg, theta0: float = 0.0) -> Dynamics:
        """Swing leg: hip pinned, thigh then shank below it (eq. 10, sw)."""
        return self._eval(self._sw, self._sw_offset, q_leg, v_leg, theta0)
