"""Gait state machine of Fig. 2, the GRF ratio α (eq. 8) and direction γ (eq. 18).

Per tick from the vertical forces F_l, F_r: FLIGHT below
``params.gait.flight_force`` in total, else DOUBLE_STANCE / LEFT_STANCE /
RIGHT_STANCE by which foot exceeds F_lim (``f_lim_ratio`` of the total, or
``f_lim_absolute``; neither: FLIGHT); a change waits for ``params.gait.debounce`` (150 ms)
and is deferred, not dropped. α = F_l / (F_l + F_r) in double stance (1, 0
in single stance, held in flight); γ = F_l,x / F_l,y bounded to
``gamma_max``, 0 below 1 N or without horizontal GRF (Section VI-C). A
non-finite reading holds that component (``GRF_INVALID``). All outputs are
discrete state (one tick of latency). One implementation, :func:`gait_step`.
"""

from __future__ import annotations

import dataclasses as dc
import math
from typing import NamedTuple

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues

from exo_drake.dynamics.leaf_system import ExoLeafSystem
from exo_drake.dynamics.jit import C1, F8, I8, R1, core, kernel, record
from exo_drake.config.params import ExoParams
from exo_drake.ports import GaitState

GAMMA_MAX_DEFAULT = 1.0
GAMMA_MIN_VERTICAL_FORCE = 1.0  # N; below it γ = 0 (eq. 18 ill-conditioned)
_NEVER = -1.0e9  # "time of last change" before any change [s]
_TIME_EPS = 1e-9  # s, tolerance of the debounce comparison (k * dt rounding)
# The state machine's memory vector (what gait_step maps to its successor).
MEMORY = ("state", "t_change", "alpha", "gamma", "fault",
          "grf_lx", "grf_lz", "grf_rx", "grf_rz")
MEMORY_SIZE = len(MEMORY)
M_STATE, M_TCHANGE, M_ALPHA, M_GAMMA, M_FAULT = range(5)   # its entries
M_GRF = slice(5, 9)                                     # [F_lx, F_lz, F_rx, F_rz]
_MEM_INDEX = np.array([1, 5, 6, 7, 8])  # the LeafSystem's "memory" state


class GaitConfig(NamedTuple):
    """The parameters the state machine logic uses (from ``params.gait``)."""

    absolute: bool = False          # f_lim_mode "absolute" (else "ratio")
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
            absolute=g.f_lim_mode == "absolute",
            f_lim_ratio=float(g.f_lim_ratio),
            f_lim_absolute=float(g.f_lim_absolute),
            flight_force=float(g.flight_force), debounce=float(g.debounce),
            use_horizontal_grf=(bool(g.use_horizontal_grf)
                                if use_horizontal_grf is None
                                else bool(use_horizontal_grf)),
            gamma_max=float(gamma_max),
            negative_force_tolerance=float(negative_force_tolerance))

    @property
    def f_lim_mode(self) -> str:
        return "absolute" if self.absolute else "ratio"


GAIT_T = record(GaitConfig)


@dc.dataclass(frozen=True)
class GaitMemory:
    """The memory vector :data:`MEMORY` as named fields (tests, queries).

    ``grf`` is the last valid (sanitised) reading [F_lx, F_lz, F_rx, F_rz].
    """

    state: GaitState = GaitState.DOUBLE_STANCE
    t_change: float = _NEVER
    alpha: float = 0.5
    gamma: float = 0.0
    fault: int = 0
    grf: tuple = (0.0, 0.0, 0.0, 0.0)

    def vector(self) -> np.ndarray:
        return np.array([float(self.state), self.t_change, self.alpha,
                         self.gamma, float(self.fault), *self.grf])

    @classmethod
    def of(cls, x) -> "GaitMemory":
        x = [float(v) for v in x]
        return cls(GaitState(int(round(x[0]))), x[1], x[2], x[3],
                   int(round(x[4])), tuple(x[5:9]))


@core
def classify_core(cfg, f_l, f_r):
    """The state the vertical forces call for (Fig. 2, no debounce)."""
    total = f_l + f_r
    if total < cfg.flight_force:
        return 0                                   # FLIGHT
    lim = cfg.f_lim_absolute if cfg.absolute else cfg.f_lim_ratio * total
    left_on, right_on = f_l > lim, f_r > lim
    if left_on and right_on:
        return 3                                   # DOUBLE_STANCE
    if left_on:
        return 1                                   # LEFT_STANCE
    if right_on:
        return 2                                   # RIGHT_STANCE
    return 0


@core
def gait_step(cfg, mem, grf_l, grf_r, t):
    """One tick at time ``t``: the memory :data:`MEMORY` after the readings
    ``grf_l``, ``grf_r`` ([F_x, F_z] each): sanitize (NaN/inf -> held,
    negative vertical -> 0, both flagged), classify (Fig. 2), debounce,
    α (eq. 8), γ (eq. 18)."""
    use_h = cfg.use_horizontal_grf
    raw = np.empty(4)
    raw[0], raw[1], raw[2], raw[3] = grf_l[0], grf_l[1], grf_r[0], grf_r[1]
    invalid = False
    for i in range(4):
        if (use_h or i % 2 == 1) and not math.isfinite(raw[i]):
            raw[i] = mem[M_GRF.start + i]
            invalid = True
    for i in (1, 3):
        if raw[i] < 0.0:
            if raw[i] < -cfg.negative_force_tolerance:
                invalid = True
            raw[i] = 0.0
    if not use_h:
        raw[0] = 0.0
        raw[2] = 0.0
    f_lx, f_l, f_r = raw[0], raw[1], raw[3]
    target = classify_core(cfg, f_l, f_r)
    state = int(round(mem[M_STATE]))
    t_change = mem[M_TCHANGE]
    if target != state and t - t_change >= cfg.debounce - _TIME_EPS:
        state, t_change = target, t
    alpha = mem[M_ALPHA]                           # flight: held
    if state == 1:
        alpha = 1.0
    elif state == 2:
        alpha = 0.0
    elif state == 3:
        total = f_l + f_r
        if total > 1e-9:
            alpha = min(1.0, max(0.0, f_l / total))
    if not use_h or f_l < GAMMA_MIN_VERTICAL_FORCE:
        gamma = 0.0
    else:
        gamma = min(cfg.gamma_max, max(-cfg.gamma_max, f_lx / f_l))
    out = np.empty(MEMORY_SIZE)
    out[M_STATE], out[M_TCHANGE] = float(state), t_change
    out[M_ALPHA], out[M_GAMMA] = alpha, gamma
    out[M_FAULT] = 1.0 if invalid else 0.0         # Fault.GRF_INVALID
    for i in range(4):
        out[M_GRF.start + i] = raw[i]
    return out


gait_tick = kernel(C1(GAIT_T, R1, R1, R1, F8))(gait_step)


_classify = kernel(I8(GAIT_T, F8, F8))(classify_core)


def classify_contact(f_left: float, f_right: float,
                     cfg: GaitConfig) -> GaitState:
    """The state the vertical forces call for (Fig. 2, no debounce)."""
    return GaitState(int(_classify(cfg, float(f_left), float(f_right))))


def gait_update(mem: GaitMemory, grf_left, grf_right, t: float,
                cfg: GaitConfig) -> GaitMemory:
    """:func:`gait_step` on a :class:`GaitMemory`."""
    return GaitMemory.of(gait_tick(
        cfg, mem.vector(), np.asarray(grf_left, dtype=float),
        np.asarray(grf_right, dtype=float), float(t)))


class GaitStateMachine(ExoLeafSystem):
    """Fig. 2 gait states, α (eq. 8), γ (eq. 18) and a GRF fault flag.

    .. pydrake_system::

        name: GaitStateMachine
        input_ports:
        - grf_left
        - grf_right
        output_ports:
        - gait_state
        - alpha
        - gamma
        - fault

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
        self._cfg = GaitConfig.from_params(
            params, use_horizontal_grf=use_horizontal_grf,
            gamma_max=gamma_max,
            negative_force_tolerance=negative_force_tolerance)
        self._period = float(params.control_period)
        self._step = gait_tick.entry()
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

    def _vector(self, context: Context) -> np.ndarray:
        """The memory vector :data:`MEMORY` as stored in ``context``."""
        xd = context.get_discrete_state()
        mem = xd.get_vector(self._i_mem).get_value()
        return np.array([xd.get_vector(self._i_state)[0], mem[0],
                         xd.get_vector(self._i_alpha)[0],
                         xd.get_vector(self._i_gamma)[0],
                         xd.get_vector(self._i_fault)[0], mem[1], mem[2],
                         mem[3], mem[4]])

    def memory(self, context: Context) -> GaitMemory:
        """The state machine's memory as stored in ``context``."""
        return GaitMemory.of(self._vector(context))

    def _update(self, context: Context, xd: DiscreteValues) -> None:
        new = self._step(self._cfg, self._vector(context),
                         self._left.Eval(context), self._right.Eval(context),
                         context.get_time())
        xd.get_mutable_vector(self._i_state).SetAtIndex(0, new[0])
        xd.get_mutable_vector(self._i_alpha).SetAtIndex(0, new[2])
        xd.get_mutable_vector(self._i_gamma).SetAtIndex(0, new[3])
        xd.get_mutable_vector(self._i_fault).SetAtIndex(0, new[4])
        xd.get_mutable_vector(self._i_mem).SetFromVector(new[_MEM_INDEX])
