"""Desired interaction torque τ_int*: transparency or the eq. (28) spring-damper.

mode "transparent": τ_int* = 0 (Section IV-A), exactly, always.

mode "haptic" (Section IV-B), per joint i of [θ0, LH, LK, RH, RK]:

    τ*_i = k_i (q_i − q*_i) + c_i q̇_i                                   (28)

with the Table V gains of the joint's leg phase (``params.haptic``:
``hip_stance``/``hip_swing``/``knee_stance``/``knee_swing``, q* in degrees
converted to radians) and k_0 = c_0 = 0 for the backpack. The left leg is in
stance when the gait state is LEFT_STANCE or DOUBLE_STANCE, the right leg when
it is RIGHT_STANCE or DOUBLE_STANCE; in FLIGHT both legs use the swing gains.
An unknown or non-finite gait-state code is treated as flight (the softer
swing gains).

Sign: eq. (28) is followed literally. τ_int is the torque the *user applies to
the exo*, so τ_int* = K(q − q*) means the user has to push with +k·(q − q*) to
hold a joint at q > q*: the exo feels like a spring pulling back towards q*,
and, through + C q̇, like a damper resisting the motion.

Filter (Section IV-B, "low-pass filtered with a cutoff frequency of 5 Hz" --
the order is not stated): a Butterworth low-pass of ``filter_order`` (default
1, i.e. a first-order low-pass; 2 is also offered) designed with
``scipy.signal.butter(order, params.haptic.filter_cutoff_hz,
fs=1/params.control_period)`` (bilinear transform, pre-warped so the -3 dB
point is exactly at the cutoff) and run per joint as a direct-form-II-
transposed recursion in discrete state, once per control period. The first
order has a monotone step response (time constant ≈ 1/(2π·5 Hz) = 31.8 ms,
no overshoot), so filtering a stance/swing gain switch never overshoots
either side's torque. The filter starts at rest (τ_int* ramps up from 0 when
the controller starts).

Output timing: ``tau_int_desired`` is discrete state, the filter output of the
last tick (inputs sampled at that tick); consumers updating at the same tick
read the previous tick's value (one period of latency).

Invalid inputs: a NaN/inf q_i or q̇_i gives a raw τ*_i = 0 for that joint (the
filtered output then decays towards 0); the output is never NaN.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.signal
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from exo_drake.params import ExoParams, Haptic, validate
from exo_drake.ports import GaitState

MODES = ("transparent", "haptic")
NQ = 5  # [θ0, LH, LK, RH, RK]


def leg_phases(gait_state: float) -> tuple[bool, bool]:
    """(left leg in stance, right leg in stance) for a GaitState code."""
    if not math.isfinite(gait_state):
        return False, False
    code = int(round(gait_state))
    left = code in (GaitState.LEFT_STANCE, GaitState.DOUBLE_STANCE)
    right = code in (GaitState.RIGHT_STANCE, GaitState.DOUBLE_STANCE)
    return left, right


def haptic_gains(haptic: Haptic, gait_state: float):
    """Diagonals (k [Nm/rad], c [Nm s/rad], q* [rad]) of eq. (28), 5 each."""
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


def spring_damper_torque(q, v, gait_state: float,
                         haptic: Haptic) -> np.ndarray:
    """Eq. (28), unfiltered: τ* = K(q − q*) + C q̇ (backpack entry 0).

    Joints with a non-finite q or q̇ give 0.
    """
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    k, c, q_star = haptic_gains(haptic, gait_state)
    ok = np.isfinite(q) & np.isfinite(v)
    tau = k * (np.where(ok, q, 0.0) - q_star) + c * np.where(ok, v, 0.0)
    return np.where(ok, tau, 0.0)


def design_lowpass(cutoff_hz: float, period: float,
                   order: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Butterworth low-pass (b, a) at ``cutoff_hz`` sampled at 1/period."""
    if order not in (1, 2):
        raise ValueError(f"filter_order: must be 1 or 2, got {order}")
    b, a = scipy.signal.butter(order, cutoff_hz, btype="low",
                               fs=1.0 / period)
    return np.asarray(b, dtype=float), np.asarray(a, dtype=float)


def lowpass_step(b: np.ndarray, a: np.ndarray, x: np.ndarray,
                 z) -> tuple[np.ndarray, np.ndarray]:
    """One direct-form-II-transposed step of the filter (b, a) for the 5
    channels: input ``x`` (5), delay line ``z`` (order x 5, row-major, flat)
    -> (output y (5), new delay line (flat))."""
    order = len(b) - 1
    z = np.asarray(z, dtype=float).reshape(order, NQ)
    y = b[0] * x + z[0]
    z_new = np.empty_like(z)
    for i in range(order):
        nxt = z[i + 1] if i + 1 < order else 0.0
        z_new[i] = b[i + 1] * x - a[i + 1] * y + nxt
    return y, z_new.ravel()


class HapticReference(LeafSystem):
    """τ_int* for transparency (0) or haptic rendering (eq. 28, Table V),
    low-passed at ``params.haptic.filter_cutoff_hz`` (Section IV-B).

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
        if mode not in MODES:
            raise ValueError(f"mode: must be one of {', '.join(MODES)}; "
                             f"got {mode!r}")
        validate(params)
        self._mode = mode
        self._haptic = params.haptic
        self._period = float(params.control_period)
        self._b, self._a = design_lowpass(params.haptic.filter_cutoff_hz,
                                          self._period, filter_order)
        self._order = filter_order
        self._q = self.DeclareVectorInputPort("q", NQ)
        self._v = self.DeclareVectorInputPort("v", NQ)
        self._gait = self.DeclareVectorInputPort("gait_state", 1)
        self._i_y = self.DeclareDiscreteState(NQ)
        # Direct-form-II-transposed delay line, order x 5 (row-major).
        self._i_z = self.DeclareDiscreteState(NQ * filter_order)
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
    def filter_coefficients(self) -> tuple[np.ndarray, np.ndarray]:
        """(b, a) of the low-pass, as ``scipy.signal.lfilter`` takes them."""
        return self._b.copy(), self._a.copy()

    def raw_torque(self, context: Context) -> np.ndarray:
        """Unfiltered τ_int* for the inputs in ``context``."""
        if self._mode == "transparent":
            return np.zeros(NQ)
        return spring_damper_torque(self._q.Eval(context),
                                    self._v.Eval(context),
                                    float(self._gait.Eval(context)[0]),
                                    self._haptic)

    def _update(self, context: Context, xd: DiscreteValues) -> None:
        if self._mode == "transparent":
            return  # state stays exactly zero
        y, z_new = lowpass_step(
            self._b, self._a, self.raw_torque(context),
            context.get_discrete_state(self._i_z).get_value())
        xd.get_mutable_vector(self._i_y).SetFromVector(y)
        xd.get_mutable_vector(self._i_z).SetFromVector(z_new)
