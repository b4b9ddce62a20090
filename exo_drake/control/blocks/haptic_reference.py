"""Desired interaction torque τ_int*: transparency or the eq. (28) spring-damper.

"transparent": τ_int* = 0 (Section IV-A). "haptic" (Section IV-B), per joint i::

    τ*_i = k_i (q_i − q*_i) + c_i q̇_i                                   (28)

with Table V's gains of the leg's phase (stance in LEFT/RIGHT_STANCE of its
side and DOUBLE_STANCE, swing otherwise), 0 for the backpack; followed
literally (τ_int is the user's torque on the exo: a spring towards q*).
Low-passed at 5 Hz (Butterworth ``filter_order`` 1, from rest) in discrete
state (one tick of latency); a non-finite q_i or q̇_i gives τ*_i = 0. One
implementation, :func:`haptic_step`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues

from exo_drake.dynamics.leaf_system import ExoLeafSystem
from exo_drake.dynamics.jit import (B1, C1, F8, R1, Tuple, config_array, core,
                                    kernel, record)
from exo_drake.control.blocks.filters import design_lowpass, df2t_core
from exo_drake.config.params import ExoParams, Haptic
from exo_drake.ports import GaitState

MODES = ("transparent", "haptic")
NQ = 5  # [θ0, LH, LK, RH, RK]


class HapticConfig(NamedTuple):
    """What :func:`haptic_step` needs (:meth:`from_params`)."""

    haptic: bool        # False: transparency, τ_int* ≡ 0
    gains: np.ndarray   # (6, 5): rows k, c, q* of the stance gains, then
    #                     of the swing gains, per coordinate (backpack 0)
    b: np.ndarray       # Butterworth numerator (order + 1)
    a: np.ndarray       # denominator

    @classmethod
    def from_params(cls, params: ExoParams, *, mode: str,
                    filter_order: int = 1) -> "HapticConfig":
        if mode not in MODES:
            raise ValueError(f"mode: must be one of {', '.join(MODES)}; "
                             f"got {mode!r}")
        b, a = design_lowpass(params.haptic.filter_cutoff_hz,
                              float(params.control_period), filter_order)
        gains = np.zeros((6, NQ))
        for row, code in ((0, GaitState.DOUBLE_STANCE),
                          (3, GaitState.FLIGHT)):
            gains[row:row + 3] = haptic_gains(params.haptic, float(code))
        return cls(mode == "haptic", config_array(gains), b, a)

    @property
    def order(self) -> int:
        return len(self.b) - 1


HAPTIC_T = record(HapticConfig, gains=2, b=1, a=1)


def haptic_gains(haptic: Haptic, gait_state: float):
    """Diagonals (k [Nm/rad], c [Nm s/rad], q* [rad]) of eq. (28), 5 each,
    for a GaitState code."""
    left, right = leg_phases(gait_state)
    rows = [None,
            haptic.hip_stance if left else haptic.hip_swing,
            haptic.knee_stance if left else haptic.knee_swing,
            haptic.hip_stance if right else haptic.hip_swing,
            haptic.knee_stance if right else haptic.knee_swing]
    k = np.array([0.0] + [r.k for r in rows[1:]])
    c = np.array([0.0] + [r.c for r in rows[1:]])
    q_star = np.array([0.0] + [math.radians(r.q_star_deg) for r in rows[1:]])
    return k, c, q_star


@core
def leg_phases_core(code):
    """(left leg in stance, right leg in stance) for a GaitState code;
    unknown or non-finite -> both swing."""
    left = right = False
    if math.isfinite(code):
        c = int(round(code))
        left = c == 1 or c == 3     # LEFT_STANCE, DOUBLE_STANCE
        right = c == 2 or c == 3    # RIGHT_STANCE, DOUBLE_STANCE
    return left, right


_leg_phases = kernel(Tuple((B1, B1))(F8))(leg_phases_core)


def leg_phases(gait_state: float) -> tuple[bool, bool]:
    """(left leg in stance, right leg in stance) for a GaitState code."""
    left, right = _leg_phases(float(gait_state))
    return bool(left), bool(right)


@core
def spring_damper_core(cfg, q, v, code):
    """Eq. (28), unfiltered: τ* = K(q − q*) + C q̇; 0 for a joint with a
    non-finite q or q̇."""
    left, right = leg_phases_core(code)
    raw = np.empty(5)
    g = cfg.gains
    for i in range(5):
        st = (left if i <= 2 else right) if i > 0 else False
        r = 0 if st else 3
        if math.isfinite(q[i]) and math.isfinite(v[i]):
            raw[i] = g[r, i] * (q[i] - g[r + 2, i]) + g[r + 1, i] * v[i]
        else:
            # A bad reading asks for nothing; the filtered output decays
            # towards 0 instead of jumping.
            raw[i] = 0.0
    return raw


@core
def haptic_step(cfg, q, v, code, y_held, z):
    """One tick: (τ_int* (5), new filter delay line) from q, q̇, the gait
    state code, the held output and delay line; transparency keeps both
    (zeros)."""
    if not cfg.haptic:
        return y_held.copy(), z.copy()
    return df2t_core(cfg.b, cfg.a, spring_damper_core(cfg, q, v, code), z)


_spring_damper = kernel(C1(HAPTIC_T, R1, R1, F8))(spring_damper_core)


haptic_tick = kernel(
    Tuple((C1, C1))(HAPTIC_T, R1, R1, F8, R1, R1))(haptic_step)


def spring_damper_torque(q, v, gait_state: float,
                         haptic: Haptic) -> np.ndarray:
    """Eq. (28), unfiltered: τ* = K(q − q*) + C q̇ (backpack entry 0).

    Joints with a non-finite q or q̇ give 0.
    """
    gains = np.zeros((6, NQ))
    for row, code in ((0, GaitState.DOUBLE_STANCE), (3, GaitState.FLIGHT)):
        gains[row:row + 3] = haptic_gains(haptic, float(code))
    cfg = HapticConfig(True, config_array(gains), config_array([1.0]),
                       config_array([1.0]))
    return _spring_damper(cfg, np.asarray(q, dtype=float),
                          np.asarray(v, dtype=float), float(gait_state))


class HapticReference(ExoLeafSystem):
    """τ_int* for transparency (0) or haptic rendering (eq. 28, Table V),
    low-passed at ``params.haptic.filter_cutoff_hz`` (Section IV-B).

    .. pydrake_system::

        name: HapticReference
        input_ports:
        - q
        - v
        - gait_state
        output_ports:
        - tau_int_desired

    Input ports:
        q (5): [θ0, LH, LK, RH, RK] [rad].
        v (5): their rates [rad/s].
        gait_state (1): GaitState code as a float.
    Output ports:
        tau_int_desired (5): filtered τ_int* [Nm], discrete state.

    Args:
        params: ``params.haptic`` and ``params.control_period`` are used.
        mode: "transparent" or "haptic".
        filter_order: Butterworth order, 1 (default) or 2.
    """

    def __init__(self, params: ExoParams, *, mode: str,
                 filter_order: int = 1) -> None:
        super().__init__()
        self._cfg = HapticConfig.from_params(params, mode=mode,
                                             filter_order=filter_order)
        self._mode = mode
        self._period = float(params.control_period)
        self._step = haptic_tick.entry()
        self._q = self.DeclareVectorInputPort("q", NQ)
        self._v = self.DeclareVectorInputPort("v", NQ)
        self._gait = self.DeclareVectorInputPort("gait_state", 1)
        self._i_y = self.DeclareDiscreteState(NQ)
        # Direct-form-II-transposed delay line, order x 5 (row-major).
        self._i_z = self.DeclareDiscreteState(NQ * self._cfg.order)
        self.DeclareStateOutputPort("tau_int_desired", self._i_y)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._period, offset_sec=0.0, update=self._update)

    @property
    def mode(self) -> str:
        return self._mode

    @property
    def period(self) -> float:
        return self._period

    @property
    def config(self) -> HapticConfig:
        return self._cfg

    @property
    def filter_coefficients(self) -> tuple[np.ndarray, np.ndarray]:
        """(b, a) of the low-pass, as ``scipy.signal.lfilter`` takes them."""
        return self._cfg.b.copy(), self._cfg.a.copy()

    def _update(self, context: Context, xd: DiscreteValues) -> None:
        if not self._cfg.haptic:
            return  # state stays exactly zero
        y, z = self._step(
            self._cfg, self._q.Eval(context), self._v.Eval(context),
            float(self._gait.Eval(context)[0]),
            context.get_discrete_state(self._i_y).get_value(),
            context.get_discrete_state(self._i_z).get_value())
        xd.get_mutable_vector(self._i_y).SetFromVector(y)
        xd.get_mutable_vector(self._i_z).SetFromVector(z)
