"""Friction compensation, eq. (11) with the Table III coefficients.

    tau_friction = c0 ⊙ s(θ̇) + c1 ⊙ θ̇,        s(θ̇) = tanh(θ̇ / band)

The compensation the controller adds (eq. 13), along the motion. The smooth
sign (``params.drive.sign_band``, 0.05 rad/s) avoids chatter at θ̇ = 0; a
non-finite velocity gives 0 Nm for that joint. Joint order LH, LK, RH, RK.
One implementation, :func:`friction_core`.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np
from pydrake.systems.framework import BasicVector, Context

from exo_drake.dynamics.leaf_system import ExoLeafSystem
from exo_drake.dynamics.jit import C1, R1, config_array, core, kernel, record
from exo_drake.config.params import ExoParams

NUM_JOINTS = 4


class FrictionConfig(NamedTuple):
    """Eq. (11) coefficients (:meth:`from_params`)."""

    c0: np.ndarray  # Coulomb [Nm], joint order
    c1: np.ndarray  # viscous [Nm s/rad]
    band: float     # smooth-sign band [rad/s]

    @classmethod
    def from_params(cls, params: ExoParams) -> "FrictionConfig":
        d = params.drive
        return cls(config_array(d.coulomb), config_array(d.viscous),
                   float(d.sign_band))


FRICTION_T = record(FrictionConfig, c0=1, c1=1)


@core
def friction_core(cfg, v):
    """c0 ⊙ tanh(v / band) + c1 ⊙ v, 0 for a non-finite entry of v."""
    out = np.empty(v.shape[0])
    for i in range(v.shape[0]):
        x = v[i]
        if math.isfinite(x):
            out[i] = cfg.c0[i] * math.tanh(x / cfg.band) + cfg.c1[i] * x
        else:
            # No compensation is the safe choice: the drive then only
            # feels its own friction.
            out[i] = 0.0
    return out


friction_step = kernel(C1(FRICTION_T, R1))(friction_core)


def friction_torque(c0: Sequence[float] | np.ndarray,
                    c1: Sequence[float] | np.ndarray,
                    v: Sequence[float] | np.ndarray,
                    band: float) -> np.ndarray:
    """Eq. (11) with a smooth sign: ``c0 * tanh(v / band) + c1 * v``.

    Elementwise over equal-length 1-D arrays. Non-finite entries of ``v``
    give 0 for that entry. ``band`` [rad/s] must be > 0.
    """
    if not (math.isfinite(band) and band > 0):
        raise ValueError(f"band: must be a finite value > 0 rad/s, got {band}")
    c0, c1, v = (np.atleast_1d(np.asarray(x, dtype=float))
                 for x in (c0, c1, v))
    c0, c1, v = np.broadcast_arrays(c0, c1, v)
    shape = v.shape
    return friction_step(FrictionConfig(config_array(c0.ravel()),
                                        config_array(c1.ravel()), float(band)),
                         np.ascontiguousarray(v.ravel())).reshape(shape)


class FrictionCompensation(ExoLeafSystem):
    """Eq. (11) friction compensation, stateless and direct-feedthrough.

    .. pydrake_system::

        name: FrictionCompensation
        input_ports:
        - joint_velocity
        output_ports:
        - tau_friction

    Input ports:
        joint_velocity (4): θ̇ [rad/s], [LH, LK, RH, RK].
    Output ports:
        tau_friction (4): c0 ⊙ tanh(θ̇/band) + c1 ⊙ θ̇ [Nm]; 0 for a joint
        whose velocity is NaN/inf.

    Coefficients: ``params.drive.coulomb`` (c0) and ``params.drive.viscous``
    (c1), already in the joint order above (Table III mapped in config/params.py);
    band ``params.drive.sign_band``.
    """

    def __init__(self, params: ExoParams) -> None:
        super().__init__()
        self._cfg = FrictionConfig.from_params(params)
        self._step = friction_step.entry()  # compile / load the kernel now
        self._v_port = self.DeclareVectorInputPort("joint_velocity",
                                                   NUM_JOINTS)
        self.DeclareVectorOutputPort("tau_friction", NUM_JOINTS,
                                     self._calc_tau)

    @property
    def config(self) -> FrictionConfig:
        return self._cfg

    @property
    def coulomb(self) -> np.ndarray:
        return self._cfg.c0.copy()

    @property
    def viscous(self) -> np.ndarray:
        return self._cfg.c1.copy()

    @property
    def band(self) -> float:
        return self._cfg.band

    def _calc_tau(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._step(self._cfg,
                                        self._v_port.Eval(context)))
