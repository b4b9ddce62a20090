"""Friction compensation, eq. (11) with the Table III coefficients.

    tau_friction = c0 ⊙ s(θ̇) + c1 ⊙ θ̇,        s(θ̇) = tanh(θ̇ / band)

``tau_friction`` is the *compensation* torque the controller adds to the
motor command (eq. 13: τ_joint = τ_motor + τ_friction); it points along the
motion. (The simulated drive's true friction resists motion with the opposite
sign.)

The smooth sign ``s`` replaces ``sign`` of eq. (11) so the command has no
jump at zero velocity (sensor noise around θ̇ = 0 would otherwise chatter the
Coulomb term between ±c0). The band is ``params.drive.sign_band``
(default 0.05 rad/s): s(±band) = ±0.76, s(±2·band) = ±0.96, s(±3·band) =
±0.995, so above about 3·band (0.15 rad/s) the compensation equals eq. (11).

Invalid readings: a NaN or ±inf velocity gives 0 Nm for *that* joint (no
compensation is the safe choice: the drive then simply feels its own
friction); the other joints are unaffected.

Joint order: left hip, left knee, right hip, right knee.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from exo_drake._jit import C1, F8, R1, core, kernel
from exo_drake.params import ExoParams, validate

NUM_JOINTS = 4


def friction_torque(c0: Sequence[float] | np.ndarray,
                    c1: Sequence[float] | np.ndarray,
                    v: Sequence[float] | np.ndarray,
                    band: float) -> np.ndarray:
    """Eq. (11) with a smooth sign: ``c0 * tanh(v / band) + c1 * v``.

    Elementwise over equal-length arrays (or broadcastable ones). Non-finite
    entries of ``v`` give 0 for that entry. ``band`` [rad/s] must be > 0.
    """
    if not (math.isfinite(band) and band > 0):
        raise ValueError(f"band: must be a finite value > 0 rad/s, got {band}")
    if (type(v) is np.ndarray and type(c0) is np.ndarray
            and type(c1) is np.ndarray and v.ndim == 1
            and v.shape == c0.shape == c1.shape and v.dtype == c0.dtype
            == c1.dtype == np.float64):
        return _friction(c0, c1, v, float(band))  # the per-tick fast path
    c0 = np.asarray(c0, dtype=float)
    c1 = np.asarray(c1, dtype=float)
    v = np.asarray(v, dtype=float)
    ok = np.isfinite(v)
    v_safe = np.where(ok, v, 0.0)
    tau = c0 * np.tanh(v_safe / band) + c1 * v_safe
    return np.where(ok, tau, 0.0)


@core
def _friction_core(c0, c1, v, band):
    """:func:`friction_torque` for equal-length float vectors."""
    out = np.empty(v.shape[0])
    for i in range(v.shape[0]):
        x = v[i]
        if math.isfinite(x):
            out[i] = c0[i] * math.tanh(x / band) + c1[i] * x
        else:
            out[i] = 0.0
    return out


@kernel(C1(R1, R1, R1, F8))
def _friction(c0, c1, v, band):
    return _friction_core(c0, c1, v, band)


class FrictionCompensation(LeafSystem):
    """Eq. (11) friction compensation, stateless and direct-feedthrough.

    Input ports:
        joint_velocity (4): θ̇ [rad/s], [LH, LK, RH, RK].
    Output ports:
        tau_friction (4): c0 ⊙ tanh(θ̇/band) + c1 ⊙ θ̇ [Nm]; 0 for a joint
        whose velocity is NaN/inf.

    Coefficients: ``params.drive.coulomb`` (c0) and ``params.drive.viscous``
    (c1), already in the joint order above (Table III mapped in params.py);
    band ``params.drive.sign_band``.
    """

    def __init__(self, params: ExoParams) -> None:
        super().__init__()
        validate(params)
        self._c0 = np.array(params.drive.coulomb, dtype=float)
        self._c1 = np.array(params.drive.viscous, dtype=float)
        self._band = float(params.drive.sign_band)
        friction_torque(self._c0, self._c1, np.zeros(NUM_JOINTS),
                        self._band)  # compile / load the kernel now
        self._v_port = self.DeclareVectorInputPort("joint_velocity",
                                                   NUM_JOINTS)
        self.DeclareVectorOutputPort("tau_friction", NUM_JOINTS,
                                     self._calc_tau)

    @property
    def coulomb(self) -> np.ndarray:
        return self._c0.copy()

    @property
    def viscous(self) -> np.ndarray:
        return self._c1.copy()

    @property
    def band(self) -> float:
        return self._band

    def _calc_tau(self, context: Context, output: BasicVector) -> None:
        v = self._v_port.Eval(context)
        output.SetFromVector(friction_torque(self._c0, self._c1, v,
                                             self._band))
