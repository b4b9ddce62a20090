"""The simplified controller's dynamics (Appendix A, eq. 10): each leg an
independent double pendulum.

What runs is a compiled fixed-base planar chain (:func:`leg_dynamics_core`,
the recursion of :mod:`exo_drake.dynamics.kernels` with the base pinned) of
:class:`LegModels`; :class:`SimplifiedDynamics` builds the same pendulums as
Drake plants (the kernel's gravity is read from them), the reference it is
tested against. Plant coordinates
``p = P q_leg + [θ0, 0]``, so ``M = Pᵀ M_p P``, ``b = Pᵀ b_p``, ``g = Pᵀ g_p``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import RevoluteJoint

from exo_drake.dynamics.jit import (B1, C1, C2, F8, R1, Tuple, config_array,
                                    core, kernel, record)
from exo_drake.dynamics.kernels import point_terms_core
from exo_drake.dynamics.plant import (AXIS, Dynamics, JointModel, as_vector,
                                      coordinate_map, offset_frame,
                                      spatial_inertia, vertical_gravity)
from exo_drake.dynamics.model import link_inertials
from exo_drake.config.params import ExoParams

STANCE, SWING = 0, 1   # the models' index in LegModels


class LegModels(NamedTuple):
    """The stance and swing double pendulums (index :data:`STANCE`,
    :data:`SWING`) as arrays for the kernels (module docstring)."""

    mass: np.ndarray     # (2, 2): [model, body] [kg]
    com: np.ndarray      # (2, 2, 2): [model, body, (x, z)] in the joint frame [m]
    inertia: np.ndarray  # (2, 2): about the CoM [kg m^2]
    knee: np.ndarray     # (2, 2): [model, (x, z)] in body 0's joint frame [m]
    P: np.ndarray        # (2, 2, 2): [model] q_leg -> p
    g0: float            # gravity [m/s^2]


LEG_MODELS_T = record(LegModels, mass=2, com=3, inertia=2, knee=2, P=3)


def leg_models(params: ExoParams, g0: float) -> LegModels:
    """Both pendulums of ``params``' link inertials (module docstring) under
    gravity ``g0``."""
    ine = link_inertials(params)
    th, sh = ine["thigh"], ine["shank_foot"]
    lt, ls = params.geometry.thigh_length, params.geometry.shank_length
    # Stance: the shank about the ankle (its frame origin, the knee, is ls
    # above it), then the thigh about the knee (its origin, the hip, lt
    # above it). Swing: the thigh about the hip, the shank about the knee.
    com = [[[sh.com_x, sh.com_z + ls], [th.com_x, th.com_z + lt]],
           [[th.com_x, th.com_z], [sh.com_x, sh.com_z]]]
    return LegModels(
        mass=config_array([[sh.mass, th.mass], [th.mass, sh.mass]]),
        com=config_array(com), inertia=config_array([[sh.inertia, th.inertia],
                                                     [th.inertia, sh.inertia]]),
        knee=config_array([[0.0, ls], [0.0, -lt]]),
        P=config_array([[[1.0, 1.0], [0.0, -1.0]], np.eye(2)]),
        g0=float(g0))


@core(inline=False)
def leg_dynamics_core(model, k, q, v, theta0):
    """(M, b, g) of eq. 10 for leg model ``k`` (:data:`STANCE` /
    :data:`SWING`) at q_leg = [hip, knee], q̇_leg and the backpack pitch θ0
    (held: its rate is not a coordinate); the paper's sign convention."""
    P = model.P[k]
    phi = np.empty(2)
    om = np.empty(2)
    p0 = P[0, 0] * q[0] + P[0, 1] * q[1] + theta0
    phi[0] = p0
    phi[1] = p0 + P[1, 0] * q[0] + P[1, 1] * q[1]
    w0 = P[0, 0] * v[0] + P[0, 1] * v[1]
    om[0] = w0
    om[1] = w0 + P[1, 0] * v[0] + P[1, 1] * v[1]
    parent = np.array([-1, 0])
    o = np.zeros((2, 2))
    c, s = np.cos(phi[0]), np.sin(phi[0])
    o[1, 0] = c * model.knee[k, 0] - s * model.knee[k, 1]
    o[1, 1] = s * model.knee[k, 0] + c * model.knee[k, 1]
    Mp = np.zeros((2, 2))
    bp = np.zeros(2)
    gp = np.zeros(2)
    J = np.zeros((2, 4))
    acc = np.zeros(2)
    for b in range(2):
        c, s = np.cos(phi[b]), np.sin(phi[b])
        cx, cz = model.com[k, b, 0], model.com[k, b, 1]
        point_terms_core(b, o[b, 0] + c * cx - s * cz,
                         o[b, 1] + s * cx + c * cz, parent, o, om, J, acc)
        m, inert = model.mass[k, b], model.inertia[k, b]
        for i in range(2):
            ei = 1.0 if i <= b else 0.0     # joint i on body b's path
            for j in range(2):
                ej = 1.0 if j <= b else 0.0
                Mp[i, j] += m * (J[0, 2 + i] * J[0, 2 + j]
                                 + J[1, 2 + i] * J[1, 2 + j]) \
                    + inert * ei * ej
            bp[i] += m * (J[0, 2 + i] * acc[0] + J[1, 2 + i] * acc[1])
            gp[i] += m * model.g0 * J[1, 2 + i]
    MP = Mp @ P
    M = P.T @ MP
    M = 0.5 * (M + M.T)
    return M, P.T @ bp, P.T @ gp


@kernel(Tuple((C2, C1, C1))(LEG_MODELS_T, B1, R1, R1, F8))
def leg_dynamics(model, stance, q, v, theta0):
    """Kernel of :func:`leg_dynamics_core` (``stance``: the stance model,
    else swing): (M, b, g)."""
    return leg_dynamics_core(model, 0 if stance else 1, q, v, theta0)


class SimplifiedDynamics:
    """Appendix A / eq. 10: each leg an independent double pendulum without
    the backpack; hip pinned in swing, ankle pinned in stance.

    ``q_leg = [hip, knee]``; the measured backpack pitch ``theta0`` sets the
    absolute link angles (as ``cos(q + θ_backpack)`` in the authors' code)
    and is held constant (its rate is not a coordinate). ``models``: the
    same pendulums for the kernel (:class:`LegModels`)."""

    def __init__(self, params: ExoParams):
        self.params = params
        g = params.geometry
        ine = link_inertials(params)
        lt, ls = g.thigh_length, g.shank_length
        # Stance: world -> ankle -> shank(+foot) -> reversed knee -> thigh.
        plant = MultibodyPlant(0.0)
        thigh = plant.AddRigidBody("thigh", spatial_inertia(ine["thigh"]))
        shank = plant.AddRigidBody("shank", spatial_inertia(ine["shank_foot"]))
        plant.AddJoint(RevoluteJoint("ankle", plant.world_frame(),
                                     offset_frame(plant, "ankle_f", shank.body_frame(), -ls),
                                     AXIS))
        plant.AddJoint(RevoluteJoint("knee_rev", shank.body_frame(),
                                     offset_frame(plant, "knee_f", thigh.body_frame(), -lt),
                                     AXIS))
        plant.Finalize()
        P = coordinate_map(plant, {"ankle": [1.0, 1.0], "knee_rev": [0.0, -1.0]})
        self._st = JointModel(plant, P)
        self._st_offset = coordinate_map(plant, {"ankle": [1.0], "knee_rev": [0.0]})
        # Swing: world -> hip -> thigh -> knee -> shank(+foot).
        plant = MultibodyPlant(0.0)
        thigh = plant.AddRigidBody("thigh", spatial_inertia(ine["thigh"]))
        shank = plant.AddRigidBody("shank", spatial_inertia(ine["shank_foot"]))
        plant.AddJoint(RevoluteJoint("hip", plant.world_frame(),
                                     thigh.body_frame(), AXIS))
        plant.AddJoint(RevoluteJoint("knee", offset_frame(plant, "knee_f",
                                                    thigh.body_frame(), -lt),
                                     shank.body_frame(), AXIS))
        plant.Finalize()
        self._sw = JointModel(plant, coordinate_map(plant, {"hip": [1.0, 0.0],
                                                        "knee": [0.0, 1.0]}))
        self._sw_offset = coordinate_map(plant, {"hip": [1.0], "knee": [0.0]})
        self.models = leg_models(params,
                                 vertical_gravity(plant, "swing pendulum"))

    def _eval(self, m: JointModel, offset: np.ndarray, q_leg, v_leg,
              theta0: float) -> Dynamics:
        m.offset = offset[:, 0] * float(theta0)
        m.set_state(as_vector(q_leg, 2, "q_leg"), as_vector(v_leg, 2, "v_leg"))
        return m.dynamics()

    def stance(self, q_leg, v_leg, theta0: float = 0.0) -> Dynamics:
        """Stance leg: ankle pinned, shank then thigh above it (eq. 10, st)."""
        return self._eval(self._st, self._st_offset, q_leg, v_leg, theta0)

    def swing(self, q_leg, v_leg, theta0: float = 0.0) -> Dynamics:
        """Swing leg: hip pinned, thigh then shank below it (eq. 10, sw)."""
        return self._eval(self._sw, self._sw_offset, q_leg, v_leg, theta0)
