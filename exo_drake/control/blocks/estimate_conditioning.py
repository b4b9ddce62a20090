"""Conditioning of the interaction-torque estimate before the virtual-mass
law (not in the paper; docs/architecture.md, "Closed-loop stability").

Only the measured residual r = τ_int − (b_i + g_i) is conditioned; the model
part stays instantaneous, τ_used = b_i + g_i + y:

0. joint stops: a leg's hip and knee residuals are 0 while a joint is within
   ``joint_stop_margin_deg`` of its stop (the impact is not an interaction);
1. low-pass: ``y[k] = a y[k−1] + (1 − a) r[k]``, ``a = exp(−2π f_c Δt)``,
   f_c = ``params.conditioning.cutoff_hz`` (10 Hz);
2. WECC, double stance: the co-contraction component p = w (n̂ · r) along the
   closed chain's null direction n̂ is low-passed apart at
   ``cocontraction_cutoff_hz`` (2 Hz), ``w = min(1, 2 min(α, 1 − α))``.

Invalid inputs pass through unchanged with the filter held. One
implementation, :func:`condition_step`, for the LeafSystem and the fused
WECC tick (the simplified controller uses its low-pass coefficient).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import (Context, DiscreteValues,
                                       ValueProducer)

from exo_drake.dynamics.leaf_system import ExoLeafSystem
from exo_drake.dynamics.jit import (B1, C1, F8, R1, R2, Tuple, config_array,
                                    core, kernel, record, types)
from exo_drake.control.blocks.filters import lowpass_coefficient
from exo_drake.control.blocks.stance_dynamics import TickDynamics
from exo_drake.config.params import ExoParams

NQ = 5
HELD_SIZE = NQ + 2   # [y (5), started, p_f]
# Below this ankle-to-ankle distance [m] (feet side by side, e.g. standing)
# the ankle line is undefined: the horizontal force pair is used.
MIN_ANKLE_DISTANCE = 0.05
__all__ = ["ConditioningConfig", "EstimateConditioning", "HELD_SIZE",
           "at_stop_core", "channel_coefficient", "joint_stop_bounds",
           "joints_at_stop", "cocontraction_direction", "condition",
           "condition_step", "double_support_weight", "lowpass_coefficient"]


def channel_coefficient(params: ExoParams) -> float:
    """a_n of the co-contraction channel: −1 (off) if
    ``cocontraction_cutoff_hz >= cutoff_hz > 0``, 1 (removed) for a cutoff
    0, else exp(−2π f_n Δt)."""
    c, dt = params.conditioning, float(params.control_period)
    if c.cutoff_hz > 0.0 and c.cocontraction_cutoff_hz >= c.cutoff_hz:
        return -1.0
    if not c.cocontraction_cutoff_hz > 0.0:
        return 1.0
    return lowpass_coefficient(c.cocontraction_cutoff_hz, dt)


def joint_stop_bounds(params: ExoParams) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) of q = [θ0, LH, LK, RH, RK] [rad] outside which a joint is
    at its stop (step 0): the ``params.limits`` ranges narrowed by
    ``conditioning.joint_stop_margin_deg``; ±inf for θ0 and for a margin 0
    (gate off)."""
    lim, m = params.limits, params.conditioning.joint_stop_margin_deg
    lo = np.full(NQ, -np.inf)
    hi = np.full(NQ, np.inf)
    if m > 0.0:
        for h, k in ((1, 2), (3, 4)):
            lo[h] = math.radians(lim.hip_min_deg + m)
            hi[h] = math.radians(lim.hip_max_deg - m)
            lo[k] = math.radians(lim.knee_min_deg + m)
            hi[k] = math.radians(lim.knee_max_deg - m)
    return config_array(lo), config_array(hi)


class ConditioningConfig(NamedTuple):
    """The filter coefficients and the joint-stop bounds
    (:meth:`from_params`)."""

    a: float     # low-pass of the residual (0 = off)
    a_n: float   # co-contraction channel (−1 = off, 1 = removed)
    stop_lo: np.ndarray  # 5: q below it = at the lower stop (step 0)
    stop_hi: np.ndarray  # 5: q above it = at the upper stop

    @classmethod
    def from_params(cls, params: ExoParams, *,
                    cocontraction: bool | None = None) -> "ConditioningConfig":
        a = lowpass_coefficient(params.conditioning.cutoff_hz,
                                float(params.control_period))
        a_n = -1.0 if cocontraction is False else channel_coefficient(params)
        return cls(a, a_n, *joint_stop_bounds(params))


CONDITIONING_T = record(ConditioningConfig, stop_lo=1, stop_hi=1)


@core
def at_stop_core(lo, hi, q):
    """Step 0: True at both joints of a leg (entries 1-2, 3-4 of q) where
    either is beyond ``lo``/``hi`` (NaN: False; θ0 never)."""
    out = np.zeros(5, dtype=np.bool_)
    for h in (1, 3):
        hit = False
        for i in (h, h + 1):
            if q[i] < lo[i] or q[i] > hi[i]:
                hit = True
        out[h] = hit
        out[h + 1] = hit
    return out


joints_at_stop = kernel(types.Array(B1, 1, "C")(R1, R1, R1))(at_stop_core)


@core
def _direction_core(Jr):
    n = np.zeros(5)
    f0, f1 = Jr[1, 0], -Jr[0, 0]
    # ‖J[:, 0]‖ is the ankle-to-ankle distance (∂ankle/∂θ0 is that vector
    # turned by 90°); feet (nearly) side by side: the horizontal pair.
    if f0 * f0 + f1 * f1 < MIN_ANKLE_DISTANCE * MIN_ANKLE_DISTANCE:
        f0, f1 = 1.0, 0.0
    nn = 0.0
    for i in range(1, 5):
        n[i] = Jr[0, i] * f0 + Jr[1, i] * f1
        nn += n[i] * n[i]
    if nn > 1e-12:
        s = 1.0 / math.sqrt(nn)
        for i in range(1, 5):
            n[i] *= s
    else:
        for i in range(5):
            n[i] = 0.0
    return n


@core
def _weight_core(alpha):
    """w = min(1, 2 min(α, 1 − α)) (0 for α outside [0, 1] or NaN)."""
    if 0.0 <= alpha <= 1.0:
        return min(1.0, 2.0 * min(alpha, 1.0 - alpha))
    return 0.0


@core
def condition_step(cfg, valid, tau_int, b, g, Jr, alpha, held, q):
    """One step (module docstring): (τ_used (5), new held state) from the
    estimate, the tick's b, g, J_r,ls, α and measured q (``valid``: the
    dynamics are; otherwise the estimate passes and the state is held).
    ``held`` = [y (5), started (1), p_f (1)] (started 0: both filters start
    at their input)."""
    ok = valid
    for i in range(5):
        if not (math.isfinite(tau_int[i]) and math.isfinite(b[i])
                and math.isfinite(g[i])):
            ok = False
    if not ok:
        return tau_int.copy(), held.copy()
    a, a_n = cfg.a, cfg.a_n
    r = np.empty(5)
    stop = at_stop_core(cfg.stop_lo, cfg.stop_hi, q)
    for i in range(5):
        r[i] = 0.0 if stop[i] else tau_int[i] - b[i] - g[i]
    started = held[5] > 0.0
    n = np.zeros(5)
    p = 0.0
    if a_n >= 0.0:
        finite = True
        for i in range(2):
            for j in range(5):
                if not math.isfinite(Jr[i, j]):
                    finite = False
        if finite:
            n = _direction_core(Jr)
            for i in range(5):
                p += n[i] * r[i]
            p *= _weight_core(alpha)
            for i in range(5):
                r[i] -= p * n[i]
    if a_n < 0.0 or a_n >= 1.0:      # channel off (p = 0) or removed
        pf = 0.0
    elif started:
        pf = a_n * held[6] + (1.0 - a_n) * p
    else:
        pf = p
    used = np.empty(5)
    new = np.empty(7)
    for i in range(5):
        y = a * held[i] + (1.0 - a) * r[i] if started else r[i]
        used[i] = b[i] + g[i] + y + pf * n[i]
        new[i] = y
    new[5] = 1.0
    new[6] = pf
    return used, new


condition_tick = kernel(
    Tuple((C1, C1))(CONDITIONING_T, B1, R1, R1, R1, R2, F8, R1, R1))(condition_step)


_direction = kernel(C1(R2))(_direction_core)


_weight = kernel(F8(F8))(_weight_core)


def cocontraction_direction(J_r_ls) -> np.ndarray:
    """n̂ (5, n̂[0] = 0): the generalized force of a right-ankle force along
    the ankle-to-ankle line in the left-stance model, normalised (zeros if
    degenerate)."""
    return _direction(np.asarray(J_r_ls, dtype=float))


def double_support_weight(alpha: float) -> float:
    """w = min(1, 2 min(α, 1 − α)) (0 for α outside [0, 1] or NaN)."""
    return float(_weight(float(alpha)))


def condition(tau_int, b, g, J_r_ls, alpha: float, held, a: float,
              a_n: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`condition_step` with coefficients ``a``, ``a_n`` (``a_n`` < 0
    turns the co-contraction channel off, >= 1 removes the component) and
    no joint-stop gate."""
    def f(x):
        return np.asarray(x, dtype=float)

    off = config_array(np.full(NQ, np.inf))
    return condition_tick(ConditioningConfig(float(a), float(a_n), -off, off),
                          True, f(tau_int), f(b), f(g), f(J_r_ls),
                          float(alpha), f(held), np.zeros(NQ))


class EstimateConditioning(ExoLeafSystem):
    """τ_int estimate -> τ_used for the virtual-mass QP (module docstring).

    .. pydrake_system::

        name: EstimateConditioning
        input_ports:
        - dynamics
        - tau_int_estimate
        - q
        output_ports:
        - tau_int_conditioned

    Input ports:
        dynamics (abstract): :class:`TickDynamics` of the tick.
        tau_int_estimate (5): eqs. 15-19 [Nm].
        q (5): [θ0, joints] measured [rad] (step 0, the joint stops).
    Output ports:
        tau_int_conditioned (5): b + g + conditioned residual [Nm] (direct
        feedthrough; cached on the inputs and the held filter state).

    Args:
        params: ``params.conditioning`` (the two cutoffs, the joint-stop
            margin), ``params.limits`` (the joint ranges),
            ``params.control_period``.
        cocontraction: False turns the double-stance co-contraction channel
            off (None: as ``params.conditioning`` says).
    """

    def __init__(self, params: ExoParams, *,
                 cocontraction: bool | None = None) -> None:
        super().__init__()
        self._period = float(params.control_period)
        self._cfg = ConditioningConfig.from_params(
            params, cocontraction=cocontraction)
        self._step = condition_tick.entry()
        self._dyn = self.DeclareAbstractInputPort("dynamics",
                                                  Value[object](None))
        self._tau = self.DeclareVectorInputPort("tau_int_estimate", NQ)
        self._q = self.DeclareVectorInputPort("q", NQ)
        self._i_held = self.DeclareDiscreteState(HELD_SIZE)
        self._cache = self.DeclareCacheEntry(
            "conditioned estimate",
            ValueProducer(allocate=lambda: Value[object](None),
                          calc=self._calc),
            prerequisites_of_calc={self.all_input_ports_ticket(),
                                   self.xd_ticket()})
        self.DeclareVectorOutputPort(
            "tau_int_conditioned", NQ,
            lambda c, o: o.SetFromVector(self._cache.Eval(c)[0]),
            prerequisites_of_calc={self._cache.ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._period, offset_sec=0.0, update=self._update)

    @property
    def config(self) -> ConditioningConfig:
        return self._cfg

    @property
    def coefficient(self) -> float:
        """a of the low-pass (0 = off)."""
        return self._cfg.a

    @property
    def channel_coefficient(self) -> float:
        """a_n of the co-contraction channel (−1 = off, 1 = removed)."""
        return self._cfg.a_n

    def _calc(self, context: Context, value) -> None:
        dyn = self._dyn.Eval(context)
        tau = self._tau.Eval(context)
        held = context.get_discrete_state(self._i_held).get_value()
        if not isinstance(dyn, TickDynamics):
            value.set_value((np.array(tau), np.array(held)))
            return
        cur = dyn.current
        value.set_value(self._step(self._cfg, dyn.valid, tau, cur.b, cur.g,
                                   dyn.J_r_ls, dyn.alpha, held,
                                   self._q.Eval(context)))

    def _update(self, context: Context, xd: DiscreteValues) -> None:
        xd.get_mutable_vector(self._i_held).SetFromVector(
            self._cache.Eval(context)[1])
