"""Gait state machine of Fig. 2, the GRF ratio α (eq. 8) and direction γ (eq. 18).

Every control period the vertical ground reaction forces F_l, F_r of the two
feet are classified (Fig. 2):

* total F_l + F_r < ``params.gait.flight_force``       -> FLIGHT
* F_l > F_lim and F_r > F_lim                          -> DOUBLE_STANCE
* only F_l > F_lim                                     -> LEFT_STANCE
* only F_r > F_lim                                     -> RIGHT_STANCE
* neither foot above F_lim (absolute mode only)        -> FLIGHT

with F_lim = ``f_lim_ratio`` · (F_l + F_r) in "ratio" mode or
F_lim = ``f_lim_absolute`` [N] in "absolute" mode (``params.gait.f_lim_mode``).
Any state may follow any other, but the state may not change more than once
every ``params.gait.debounce`` s (150 ms, Fig. 2): a change the forces call
for earlier is deferred (not dropped) -- it happens at the first tick at which
the forces still call for a different state and the debounce has run out. The
time of the last change is kept in discrete state. The first change after
start-up is not debounced.

α (eq. 8) = F_l / (F_l + F_r), clamped to [0, 1], in double stance; α = 1 in
left stance, 0 in right stance (so eqs. 5-7 reduce to the single-stance
dynamics); in flight α holds its last value (the dynamics blend the controller
resumes with is then the one it left with, and no 0/0 occurs).

γ (eq. 18) = F_l,x / F_l,y of the *left* foot, bounded to |γ| <= ``gamma_max``
(default 1.0: a friction-cone-like limit, the foot would slip long before a
horizontal force equal to the vertical one), and 0 when F_l,y < 1 N
(``GAMMA_MIN_VERTICAL_FORCE``) or in insole/FSR mode
(``use_horizontal_grf=False``, Section VI-C: only vertical forces are
measured, horizontal GRF assumed ~0).

Invalid readings: a NaN/inf component holds the last valid reading of that
component (0 N before the first valid one); a negative vertical force is
clamped to 0 N. Either sets ``Fault.GRF_INVALID`` on the ``fault`` output for
that tick (not latched). Horizontal components may be negative (braking); in
FSR mode they are ignored entirely (never a fault).

All outputs are *discrete state*, updated once per tick by the periodic
discrete update at ``params.control_period``: they are constant between ticks
and every consumer in the controller Diagram sees the same values within a
tick. Consumers updating at the same tick read the previous tick's values (one
control period, 3 ms, of latency).

Port ``gait_state`` carries :class:`exo_drake.ports.GaitState` as a float.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from exo_drake.params import ExoParams, validate
from exo_drake.ports import Fault, GaitState

GAMMA_MAX_DEFAULT = 1.0
GAMMA_MIN_VERTICAL_FORCE = 1.0  # N; below it γ = 0 (eq. 18 ill-conditioned)
_NEVER = -1.0e9  # "time of last change" before any change [s]
_TIME_EPS = 1e-9  # s, tolerance of the debounce comparison (k * dt rounding)


@dc.dataclass(frozen=True)
class GaitConfig:
    """The parameters the state machine logic uses (from ``params.gait``)."""

    f_lim_mode: str = "ratio"
    f_lim_ratio: float = 0.1
    f_lim_absolute: float = 50.0
    flight_force: float = 20.0
    debounce: float = 0.150
    use_horizontal_grf: bool = True
    gamma_max: float = GAMMA_MAX_DEFAULT
    negative_force_tolerance: float = 0.0

    @classmethod
    def from_params(cls, params: ExoParams, *,
                    use_horizontal_grf: bool | None = None,
                    gamma_max: float = GAMMA_MAX_DEFAULT,
                    negative_force_tolerance: float = 0.0) -> "GaitConfig":
        g = params.gait
        if not (math.isfinite(gamma_max) and gamma_max > 0):
            raise ValueError(f"gamma_max: must be a finite value > 0, "
                             f"got {gamma_max}")
        if not (math.isfinite(negative_force_tolerance)
                and negative_force_tolerance >= 0):
            raise ValueError("negative_force_tolerance: must be a finite "
                             f"value >= 0 N, got {negative_force_tolerance}")
        return cls(
            f_lim_mode=g.f_lim_mode, f_lim_ratio=float(g.f_lim_ratio),
            f_lim_absolute=float(g.f_lim_absolute),
            flight_force=float(g.flight_force), debounce=float(g.debounce),
            use_horizontal_grf=(bool(g.use_horizontal_grf)
                                if use_horizontal_grf is None
                                else bool(use_horizontal_grf)),
            gamma_max=float(gamma_max),
            negative_force_tolerance=float(negative_force_tolerance))


@dc.dataclass(frozen=True)
class GaitMemory:
    """Everything the state machine remembers between ticks.

    ``grf`` is the last valid (sanitised) reading [F_lx, F_lz, F_rx, F_rz].
    """

    state: GaitState = GaitState.DOUBLE_STANCE
    t_change: float = _NEVER
    alpha: float = 0.5
    gamma: float = 0.0
    fault: int = 0
    grf: tuple = (0.0, 0.0, 0.0, 0.0)


def sanitize_grf(grf_left, grf_right, last_valid, cfg: GaitConfig):
    """Returns (grf [F_lx, F_lz, F_rx, F_rz] as an array, invalid: bool).

    NaN/inf components hold ``last_valid``; negative vertical components are
    clamped to 0 (flagged only below -negative_force_tolerance); in FSR mode
    the horizontal components are 0 and never flagged.
    """
    out, invalid = _sanitize(grf_left, grf_right, last_valid, cfg)
    return np.array(out), invalid


def _floats(x) -> list:
    return x.tolist() if isinstance(x, np.ndarray) else [float(v) for v in x]


def _sanitize(grf_left, grf_right, last_valid, cfg: GaitConfig):
    """:func:`sanitize_grf` on Python floats: (list of 4, invalid)."""
    left, right = _floats(grf_left), _floats(grf_right)
    out = [left[0], left[1], right[0], right[1]]
    last = _floats(last_valid)
    h = cfg.use_horizontal_grf
    invalid = False
    for i in range(4):
        if (h or i % 2 == 1) and not math.isfinite(out[i]):
            out[i] = float(last[i])
            invalid = True
    for i in (1, 3):
        if out[i] < 0.0:
            if out[i] < -cfg.negative_force_tolerance:
                invalid = True
            out[i] = 0.0
    if not h:
        out[0] = out[2] = 0.0
    return out, invalid


def f_lim(f_left: float, f_right: float, cfg: GaitConfig) -> float:
    """Fig. 2 threshold: absolute [N] or a ratio of the total vertical force."""
    if cfg.f_lim_mode == "absolute":
        return cfg.f_lim_absolute
    return cfg.f_lim_ratio * (f_left + f_right)


def classify_contact(f_left: float, f_right: float,
                     cfg: GaitConfig) -> GaitState:
    """The state the vertical forces call for (Fig. 2, no debounce)."""
    total = f_left + f_right
    if total < cfg.flight_force:
        return GaitState.FLIGHT
    lim = f_lim(f_left, f_right, cfg)
    left_on, right_on = f_left > lim, f_right > lim
    if left_on and right_on:
        return GaitState.DOUBLE_STANCE
    if left_on:
        return GaitState.LEFT_STANCE
    if right_on:
        return GaitState.RIGHT_STANCE
    return GaitState.FLIGHT


def compute_alpha(state: GaitState, f_left: float, f_right: float,
                  alpha_prev: float) -> float:
    """Eq. (8) in double stance, 1 / 0 in left / right stance, hold in flight."""
    if state == GaitState.LEFT_STANCE:
        return 1.0
    if state == GaitState.RIGHT_STANCE:
        return 0.0
    if state == GaitState.DOUBLE_STANCE:
        total = f_left + f_right
        if total > 1e-9:
            return min(1.0, max(0.0, f_left / total))
    return float(alpha_prev)


def compute_gamma(f_left_x: float, f_left_z: float, cfg: GaitConfig) -> float:
    """Eq. (18), bounded to ±gamma_max; 0 in FSR mode or when F_l,y < 1 N."""
    if not cfg.use_horizontal_grf or f_left_z < GAMMA_MIN_VERTICAL_FORCE:
        return 0.0
    return min(cfg.gamma_max, max(-cfg.gamma_max, f_left_x / f_left_z))


def gait_update(mem: GaitMemory, grf_left, grf_right, t: float,
                cfg: GaitConfig) -> GaitMemory:
    """One tick of the state machine at time ``t`` (pure function)."""
    grf, invalid = _sanitize(grf_left, grf_right, mem.grf, cfg)
    f_lx, f_l, _, f_r = grf
    target = classify_contact(f_l, f_r, cfg)
    state, t_change = mem.state, mem.t_change
    if target != state and t - t_change >= cfg.debounce - _TIME_EPS:
        state, t_change = target, t
    return GaitMemory(
        state=state, t_change=t_change,
        alpha=compute_alpha(state, f_l, f_r, mem.alpha),
        gamma=compute_gamma(f_lx, f_l, cfg),
        fault=int(Fault.GRF_INVALID) if invalid else 0,
        grf=tuple(grf))


class GaitStateMachine(LeafSystem):
    """Fig. 2 gait states, α (eq. 8), γ (eq. 18) and a GRF fault flag.

    Input ports:
        grf_left (2), grf_right (2): [F_x forward, F_z up] on each foot [N].
    Output ports (all discrete state, see the module docstring):
        gait_state (1): GaitState code as a float.
        alpha (1): eq. 8 in [0, 1].
        gamma (1): eq. 18 in [-gamma_max, gamma_max].
        fault (1): Fault.GRF_INVALID bit for the last tick, as a float.

    Args:
        params: ``params.gait`` and ``params.control_period`` are used.
        use_horizontal_grf: None -> ``params.gait.use_horizontal_grf``;
            False = insole/FSR mode (γ = 0, horizontal inputs ignored).
        gamma_max: bound on |γ| (friction-cone-like limit, default 1.0).
        negative_force_tolerance: vertical readings in [-tol, 0) are clamped
            to 0 without a fault (force-plate noise); default 0 N.
        initial_state: state in the default context (α = 0.5, γ = 0).
    """

    def __init__(self, params: ExoParams, *,
                 use_horizontal_grf: bool | None = None,
                 gamma_max: float = GAMMA_MAX_DEFAULT,
                 negative_force_tolerance: float = 0.0,
                 initial_state: GaitState = GaitState.DOUBLE_STANCE) -> None:
        super().__init__()
        validate(params)
        self._cfg = GaitConfig.from_params(
            params, use_horizontal_grf=use_horizontal_grf,
            gamma_max=gamma_max,
            negative_force_tolerance=negative_force_tolerance)
        self._period = float(params.control_period)
        initial_state = GaitState(initial_state)
        init = GaitMemory(state=initial_state,
                          alpha={GaitState.LEFT_STANCE: 1.0,
                                 GaitState.RIGHT_STANCE: 0.0}.get(
                                     initial_state, 0.5))
        self._left = self.DeclareVectorInputPort("grf_left", 2)
        self._right = self.DeclareVectorInputPort("grf_right", 2)
        self._i_state = self.DeclareDiscreteState([float(init.state)])
        self._i_alpha = self.DeclareDiscreteState([init.alpha])
        self._i_gamma = self.DeclareDiscreteState([init.gamma])
        self._i_fault = self.DeclareDiscreteState([float(init.fault)])
        # Memory: [t_change, F_lx, F_lz, F_rx, F_rz] (last valid reading).
        self._i_mem = self.DeclareDiscreteState(
            np.array([init.t_change, *init.grf]))
        self.DeclareStateOutputPort("gait_state", self._i_state)
        self.DeclareStateOutputPort("alpha", self._i_alpha)
        self.DeclareStateOutputPort("gamma", self._i_gamma)
        self.DeclareStateOutputPort("fault", self._i_fault)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._period, offset_sec=0.0, update=self._update)

    @property
    def config(self) -> GaitConfig:
        return self._cfg

    @property
    def period(self) -> float:
        return self._period

    def memory(self, context: Context) -> GaitMemory:
        """The state machine's memory as stored in ``context``."""
        xd = context.get_discrete_state()
        mem = xd.get_vector(self._i_mem).CopyToVector()
        return GaitMemory(
            state=GaitState(int(round(xd.get_vector(self._i_state)[0]))),
            t_change=float(mem[0]),
            alpha=float(xd.get_vector(self._i_alpha)[0]),
            gamma=float(xd.get_vector(self._i_gamma)[0]),
            fault=int(round(xd.get_vector(self._i_fault)[0])),
            grf=tuple(float(x) for x in mem[1:]))

    def _update(self, context: Context, xd: DiscreteValues) -> None:
        new = gait_update(self.memory(context), self._left.Eval(context),
                          self._right.Eval(context), context.get_time(),
                          self._cfg)
        xd.get_mutable_vector(self._i_state).SetAtIndex(0, float(new.state))
        xd.get_mutable_vector(self._i_alpha).SetAtIndex(0, new.alpha)
        xd.get_mutable_vector(self._i_gamma).SetAtIndex(0, new.gamma)
        xd.get_mutable_vector(self._i_fault).SetAtIndex(0, float(new.fault))
        xd.get_mutable_vector(self._i_mem).SetFromVector(
            np.array([new.t_change, *new.grf]))
