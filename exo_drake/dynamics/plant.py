"""Planar MultibodyPlants of the exo's links and their M, b, g in the
paper's coordinates: the pieces every dynamics model here is built from
(:mod:`exo_drake.dynamics.whole_body` for WECC's whole body,
:mod:`exo_drake.dynamics.simplified` for Appendix A's double pendulum).

Sign convention (paper): ``M q̈ + b + g = Sᵀ τ_joint + τ_int`` with
``g = -CalcGravityGeneralizedForces`` and ``b = CalcBiasTerm``. A model's
Drake joint coordinates ``p`` are a constant linear map of the paper's q,
``p = P q (+ offset)``, so ``M_q = Pᵀ M_p P``, ``b_q = Pᵀ b_p``,
``g_q = Pᵀ g_p``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (FixedOffsetFrame, JacobianWrtVariable,
                                    RotationalInertia, SpatialInertia)

from exo_drake.dynamics.model import PlanarInertial

AXIS = np.array([0.0, -1.0, 0.0])  # every joint: positive swings a leg forward


class Dynamics(NamedTuple):
    """``M q̈ + b + g`` terms of one model (paper sign convention)."""

    M: np.ndarray
    b: np.ndarray
    g: np.ndarray


def spatial_inertia(p: PlanarInertial) -> SpatialInertia:
    """A link's SpatialInertia about its body origin from its planar
    inertial (mass, CoM in the sagittal plane, inertia about y)."""
    return SpatialInertia.MakeFromCentralInertia(
        p.mass, [p.com_x, 0.0, p.com_z],
        RotationalInertia(p.inertia, p.inertia, p.inertia))


def offset_frame(plant: MultibodyPlant, name: str, parent, z: float = 0.0):
    """A frame ``z`` along ``parent``'s z axis (a joint's place on a link)."""
    return plant.AddFrame(FixedOffsetFrame(
        name, parent, RigidTransform([0.0, 0.0, z])))


def vertical_gravity(plant: MultibodyPlant, name: str) -> float:
    """g0 [m/s^2] of ``plant``'s gravity, which must point along −z (the
    compiled planar models take it as one number); ``name`` for the
    error."""
    gvec = plant.gravity_field().gravity_vector()
    if abs(gvec[0]) > 0 or abs(gvec[1]) > 0:
        raise AssertionError(f"{name}: gravity not along -z")
    return float(-gvec[2])


def as_vector(x, n: int, name: str) -> np.ndarray:
    """``x`` as a float vector of ``n`` entries (ValueError naming it)."""
    a = np.asarray(x, dtype=float).reshape(-1)
    if a.shape != (n,):
        raise ValueError(f"{name}: expected {n} values, got shape {np.shape(x)}")
    return a


class JointModel:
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


def coordinate_map(plant: MultibodyPlant, rows: dict[str, list[float]]) -> np.ndarray:
    """Rows of the q -> p map keyed by joint name (one position each)."""
    n = plant.num_positions()
    width = len(next(iter(rows.values())))
    P = np.zeros((n, width))
    for name, row in rows.items():
        P[plant.GetJointByName(name).position_start(), :] = row
    return P
