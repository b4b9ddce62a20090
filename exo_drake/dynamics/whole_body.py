"""Whole-body (WECC) dynamics on Drake (eqs. 1, 4-7, 9; Appendix B).

Drake ``MultibodyPlant`` s built from the link inertials of
:mod:`exo_drake.dynamics.model` (feet lumped into the shanks): M, b, g from
``CalcMassMatrix``, ``CalcBiasTerm``, ``-CalcGravityGeneralizedForces``, so
``M q̈ + b + g = Sᵀ τ_joint + τ_int`` with ``q = [θ0, LH, LK, RH, RK]``.
Single stance: rooted at the stance ankle, ``p = P q``; flight: a
``PlanarJoint`` at the hip axis. The per-tick path
(:meth:`WholeBodyDynamics.stance_all`) is the compiled recursion of
:mod:`exo_drake.dynamics.kernels`, tested equal to these plants.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame, PlanarJoint, RevoluteJoint

from exo_drake.dynamics.jit import config_array
from exo_drake.dynamics.plant import (AXIS, Dynamics, JointModel, as_vector,
                                      coordinate_map, offset_frame,
                                      spatial_inertia, vertical_gravity)
from exo_drake.dynamics.kernels import (S_B, S_G, S_M, PlanarModel, blend_arrays,
                                        planar_stances)
from exo_drake.dynamics.model import link_inertials
from exo_drake.config.params import ExoParams

SIDES = ("left", "right")


def _side(side: str) -> str:
    if side not in SIDES:
        raise ValueError(f"side: must be 'left' or 'right', got {side!r}")
    return side


class StanceSet(NamedTuple):
    """Everything one controller tick needs, computed once (eqs. 1, 16, 17)."""

    ls: Dynamics
    rs: Dynamics
    J_r_ls: np.ndarray  # 2x5 right-ankle Jacobian in the left-stance model
    J_l_rs: np.ndarray  # 2x5 left-ankle Jacobian in the right-stance model


class WholeBodyDynamics:
    """The WECC model: flight (eq. 9), left/right stance (eq. 1), double
    stance by GRF-ratio interpolation (eqs. 4-7), free-ankle Jacobians
    (eqs. 16-17). Each model owns a finalized plant and a cached context."""

    def __init__(self, params: ExoParams):
        self.params = params
        self._inertials = link_inertials(params)
        self._stance = {s: self._build_stance(s) for s in SIDES}
        self._flight = self._build_flight()
        self._planar = planar_model(params, self._flight.plant)
        ss = self.stance_all(np.zeros(5), np.zeros(5))  # compile / load
        blend(0.5, ss.ls, ss.rs)
        ia = params.drive.apparent_inertia
        self._rotor = np.diag([0.0, ia, ia, ia, ia])

    # -- construction ------------------------------------------------------
    def _add_leg_bodies(self, plant, side):
        ine = self._inertials
        thigh = plant.AddRigidBody(f"{side}_thigh", spatial_inertia(ine["thigh"]))
        shank = plant.AddRigidBody(f"{side}_shank", spatial_inertia(ine["shank_foot"]))
        return thigh, shank

    def _build_stance(self, side: str) -> JointModel:
        g = self.params.geometry
        lt, ls = g.thigh_length, g.shank_length
        other = "right" if side == "left" else "left"
        plant = MultibodyPlant(0.0)
        backpack = plant.AddRigidBody("backpack",
                                      spatial_inertia(self._inertials["backpack"]))
        st_thigh, st_shank = self._add_leg_bodies(plant, side)
        sw_thigh, sw_shank = self._add_leg_bodies(plant, other)
        st_ankle = offset_frame(plant, "stance_ankle", st_shank.body_frame(), -ls)
        st_knee_on_thigh = offset_frame(plant, "stance_knee", st_thigh.body_frame(), -lt)
        sw_knee = offset_frame(plant, "swing_knee", sw_thigh.body_frame(), -lt)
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

        P = coordinate_map(plant, {
            "ankle": row(c0=1.0, **{f"c{h}": 1.0, f"c{k}": 1.0}),
            "knee_rev": row(**{f"c{k}": -1.0}),
            "hip_rev": row(**{f"c{h}": -1.0}),
            "swing_hip": row(**{f"c{sh}": 1.0}),
            "swing_knee": row(**{f"c{sk}": 1.0}),
        })
        model = JointModel(plant, P)
        model.free_ankle = (sw_shank.body_frame(), [0.0, 0.0, -ls])
        model.bodies = {"backpack": backpack, "stance_thigh": st_thigh,
                        "stance_shank": st_shank, "swing_thigh": sw_thigh,
                        "swing_shank": sw_shank}
        return model

    def _build_flight(self) -> JointModel:
        lt = self.params.geometry.thigh_length
        plant = MultibodyPlant(0.0)
        backpack = plant.AddRigidBody("backpack",
                                      spatial_inertia(self._inertials["backpack"]))
        to_plane = RigidTransform(RollPitchYaw(np.pi / 2, 0.0, 0.0), np.zeros(3))
        F = plant.AddFrame(FixedOffsetFrame("plane_world", plant.world_frame(),
                                            to_plane))
        M = plant.AddFrame(FixedOffsetFrame("plane_backpack",
                                            backpack.body_frame(), to_plane))
        plant.AddJoint(PlanarJoint("base", F, M, np.zeros(3)))
        ankles = {}
        for side in SIDES:
            thigh, shank = self._add_leg_bodies(plant, side)
            knee = offset_frame(plant, f"{side}_knee_frame", thigh.body_frame(), -lt)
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
        model = JointModel(plant, P)
        model.ankles = ankles
        return model

    # -- public API ----------------------------------------------------------
    def flight(self, q_fly, v_fly) -> Dynamics:
        """Eq. 9 for ``q_fly = [x0, z0, θ0, θ1..θ4]`` (hip axis position)."""
        m = self._flight
        m.set_state(as_vector(q_fly, 7, "q_fly"), as_vector(v_fly, 7, "v_fly"))
        return m.dynamics()

    def flight_ankle_jacobian(self, side: str, q_fly) -> np.ndarray:
        """2x7 Jacobian of the ``side`` ankle [x, z] in the flight model."""
        m = self._flight
        m.set_state(as_vector(q_fly, 7, "q_fly"), np.zeros(7))
        return m.point_jacobian(*m.ankles[_side(side)])

    def ankle_position(self, side: str, q) -> np.ndarray:
        """[x, z] of the ``side`` ankle relative to the hip axis."""
        m = self._flight
        m.set_state(np.r_[0.0, 0.0, as_vector(q, 5, "q")], np.zeros(7))
        return m.point_position(*m.ankles[_side(side)])

    def stance(self, side: str, q, v) -> Dynamics:
        """Eq. 1: the ``side`` ankle hinged to the ground (Appendix B)."""
        m = self._stance[_side(side)]
        m.set_state(as_vector(q, 5, "q"), as_vector(v, 5, "v"))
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
        m.set_state(as_vector(q, 5, "q"), np.zeros(5))
        return m.point_jacobian(*m.free_ankle)

    def stance_all(self, q, v) -> StanceSet:
        """Both stance models and both free-ankle Jacobians at one state --
        the per-tick path: the flight model's M, b, g, ankle Jacobians and
        ankle bias accelerations by the compiled planar recursion over the
        same links (:mod:`exo_drake.dynamics.kernels`), projected through
        each ankle constraint. Equal to the two Drake stance plants and to
        one Drake flight-plant evaluation
        (:mod:`exo_drake.reference.dynamics`) to rounding, tested to 1e-9."""
        return stance_set(*planar_stances(self._planar, as_vector(q, 5, "q"),
                                          as_vector(v, 5, "v")))

    @property
    def planar(self) -> PlanarModel:
        """The link arrays of the compiled recursion (the controller's
        per-tick model)."""
        return self._planar

    def rotor_inertia_matrix(self) -> np.ndarray:
        """diag(0, Ia, Ia, Ia, Ia): apparent rotor inertia on the joints
        (Table II, 1.87 kg m^2) that the motors must also accelerate."""
        return self._rotor.copy()

    def stance_model(self, side: str) -> JointModel:
        """The underlying plant/context of a stance model (tests, analysis)."""
        return self._stance[_side(side)]

    @property
    def flight_model(self) -> JointModel:
        return self._flight


def planar_model(params: ExoParams, flight_plant: MultibodyPlant
                 ) -> PlanarModel:
    """The five links of the flight model as the arrays of the compiled
    recursion (:mod:`exo_drake.dynamics.kernels`): the link inertials and
    geometry the Drake plants are built from, gravity read from
    ``flight_plant``."""
    inertials = link_inertials(params)
    g = params.geometry
    lt, ls = g.thigh_length, g.shank_length
    # Bodies: backpack, left thigh, left shank, right thigh, right shank.
    ine = [inertials["backpack"], inertials["thigh"],
           inertials["shank_foot"], inertials["thigh"],
           inertials["shank_foot"]]
    return PlanarModel(
        config_array([-1, 0, 1, 0, 3], np.int64),
        config_array([[0.0, 0.0], [0.0, 0.0], [0.0, -lt], [0.0, 0.0],
                      [0.0, -lt]]),
        config_array([p.mass for p in ine]),
        config_array([[p.com_x, p.com_z] for p in ine]),
        config_array([p.inertia for p in ine]),
        config_array([[0.0, -ls], [0.0, -ls]]),  # on bodies 2, 4
        vertical_gravity(flight_plant, "flight plant"))


def stance_set(S: np.ndarray, J: np.ndarray) -> StanceSet:
    """A :class:`StanceSet` from the packed kernel outputs (S (2, 35): per
    side [M row-major, b, g]; J (2, 2, 5): [J_r,ls, J_l,rs])."""
    return StanceSet(Dynamics(S[0, S_M].reshape(5, 5), S[0, S_B], S[0, S_G]),
                     Dynamics(S[1, S_M].reshape(5, 5), S[1, S_B], S[1, S_G]),
                     J[0], J[1])


def blend(alpha: float, ls: Dynamics, rs: Dynamics) -> Dynamics:
    """Eqs. 5-7 interpolation of two stance models:
    ``α X_ls + (1 − α) X_rs`` for X in M, b, g (same shapes)."""
    a = float(alpha)
    return Dynamics(*blend_arrays(a, ls.M, ls.b, ls.g, rs.M, rs.b, rs.g))
