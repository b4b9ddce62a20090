"""GRF-ratio blending: the dynamics of the current gait state, once per tick.

From q, q̇, the gait state and α (eq. 8), ONE abstract :class:`TickDynamics`:
``ls``, ``rs`` (eq. 1: M, b, g), the free-ankle Jacobians ``J_r_ls``,
``J_l_rs`` (eqs. 16-17), ``current`` (the stance model, or in double stance
and flight the blend ``α X_ls + (1 − α) X_rs`` of eqs. 4-7), ``alpha`` as
used and ``valid``. Cached on the input ports only, so the estimator and the
QP share one evaluation per tick. Non-finite inputs give ``valid=False``
with NaN arrays. One implementation, :func:`tick_dynamics_core`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import Context

from exo_drake.dynamics.leaf_system import ExoLeafSystem
from exo_drake.dynamics.jit import (B1, C1, C2, C3, F8, I8, R1, Tuple,
                                    all_finite, core, kernel)
from exo_drake.dynamics.whole_body import Dynamics, WholeBodyDynamics
from exo_drake.dynamics.kernels import (PLANAR_T, S_B, S_G, S_M, STANCE_SET_SIZE,
                                        blend_core, stance_set_core)
from exo_drake.config.params import ExoParams
from exo_drake.ports import GaitState

NQ = 5  # [θ0, LH, LK, RH, RK]


class TickDynamics(NamedTuple):
    """The controller's dynamics for one tick (treat the arrays as
    read-only: every reader of the tick shares them)."""

    gait_state: GaitState
    alpha: float          # α used for ``current`` (eqs. 5-7)
    current: Dynamics     # M, b, g of the current state (ls, rs or blend)
    ls: Dynamics          # left stance (eq. 1)
    rs: Dynamics          # right stance (eq. 1)
    J_r_ls: np.ndarray    # 2x5, right ankle [x, z] in the ls model (eq. 16)
    J_l_rs: np.ndarray    # 2x5, left ankle [x, z] in the rs model (eq. 17)
    valid: bool = True

    @property
    def double_stance_like(self) -> bool:
        """True in double stance and flight (the blended model is used)."""
        return self.gait_state in (GaitState.DOUBLE_STANCE, GaitState.FLIGHT)


@core
def state_from_code_core(code):
    """GaitState code for a float; unknown or non-finite -> FLIGHT (0)."""
    if not math.isfinite(code):
        return 0
    c = int(round(code))
    return c if 0 <= c <= 3 else 0


_state_from_code = kernel(I8(F8))(state_from_code_core)


def gait_state_from_code(code: float) -> GaitState:
    """GaitState for a float code; unknown or non-finite -> FLIGHT."""
    return GaitState(int(_state_from_code(float(code))))


@core
def tick_dynamics_core(model, q, v, code, alpha_in):
    """The dynamics of the tick (module docstring): (gait state, α used,
    valid, M, b, g of the current model, S (2, 35) = [M, b, g] of the left
    and right stance models, J (2, 2, 5) = [J_r,ls, J_l,rs]); NaN arrays
    when not valid."""
    state = state_from_code_core(code)
    valid = True
    if state == 1:
        alpha = 1.0
    elif state == 2:
        alpha = 0.0
    else:
        alpha = alpha_in
        if not math.isfinite(alpha):
            valid = False
        else:
            alpha = min(1.0, max(0.0, alpha))
    if valid and not (all_finite(q) and all_finite(v)):
        valid = False
    if not valid:
        M = np.full((5, 5), np.nan)
        b = np.full(5, np.nan)
        return (state, alpha, False, M, b, b.copy(),
                np.full((2, STANCE_SET_SIZE), np.nan), np.full((2, 2, 5), np.nan))
    S, J = stance_set_core(model, q, v)
    Mls, bls, gls = S[0, S_M].reshape((5, 5)), S[0, S_B], S[0, S_G]
    Mrs, brs, grs = S[1, S_M].reshape((5, 5)), S[1, S_B], S[1, S_G]
    if state == 1:
        M, b, g = Mls.copy(), bls.copy(), gls.copy()
    elif state == 2:
        M, b, g = Mrs.copy(), brs.copy(), grs.copy()
    else:
        M, b, g = blend_core(alpha, Mls, bls, gls, Mrs, brs, grs)
    return state, alpha, True, M, b, g, S, J


tick_dynamics = kernel(Tuple((I8, F8, B1, C2, C1, C1, C2, C3))(
    PLANAR_T, R1, R1, F8, F8))(tick_dynamics_core)


def as_tick_dynamics(out) -> TickDynamics:
    """A :class:`TickDynamics` from the outputs of :func:`tick_dynamics`."""
    state, alpha, valid, M, b, g, S, J = out
    ls = Dynamics(S[0, S_M].reshape(5, 5), S[0, S_B], S[0, S_G])
    rs = Dynamics(S[1, S_M].reshape(5, 5), S[1, S_B], S[1, S_G])
    return TickDynamics(GaitState(int(state)), float(alpha), Dynamics(M, b, g),
                        ls, rs, J[0], J[1], bool(valid))


def invalid_tick_dynamics(state: GaitState, alpha: float) -> TickDynamics:
    nan5 = np.full(NQ, np.nan)
    nan = Dynamics(np.full((NQ, NQ), np.nan), nan5, nan5)
    J = np.full((2, NQ), np.nan)
    return TickDynamics(state, float(alpha), nan, nan, nan, J, J, False)


def compute_tick_dynamics(wbd: WholeBodyDynamics, q, v, gait_code: float,
                          alpha_in: float) -> TickDynamics:
    """The value of the output port for these inputs (module docstring)."""
    return as_tick_dynamics(tick_dynamics(
        wbd.planar, np.asarray(q, dtype=float), np.asarray(v, dtype=float),
        float(gait_code), float(alpha_in)))


class StanceDynamics(ExoLeafSystem):
    """Dynamics of the current gait state (eqs. 1, 4-7, 16-17), once per tick.

    .. pydrake_system::

        name: StanceDynamics
        input_ports:
        - q
        - v
        - gait_state
        - alpha
        output_ports:
        - dynamics

    Input ports:
        q (5): [θ0, LH, LK, RH, RK] [rad].
        v (5): their rates [rad/s].
        gait_state (1): GaitState code as a float.
        alpha (1): eq. 8 GRF ratio (used in double stance and flight).
    Output ports:
        dynamics (abstract): a :class:`TickDynamics`, cached on the inputs.

    Args:
        params: the exo parameters (a :class:`WholeBodyDynamics` is built
            from them unless ``dynamics`` is given).
        dynamics: an existing :class:`WholeBodyDynamics` to share.
    """

    def __init__(self, params: ExoParams, *,
                 dynamics: WholeBodyDynamics | None = None) -> None:
        super().__init__()
        self._wbd = dynamics if dynamics is not None else WholeBodyDynamics(
            params)
        self._step = tick_dynamics.entry()
        self._q = self.DeclareVectorInputPort("q", NQ)
        self._v = self.DeclareVectorInputPort("v", NQ)
        self._gait = self.DeclareVectorInputPort("gait_state", 1)
        self._alpha = self.DeclareVectorInputPort("alpha", 1)
        self.num_calcs = 0  # how often the plant computation ran (tests)
        self.DeclareAbstractOutputPort(
            "dynamics",
            alloc=lambda: Value[object](invalid_tick_dynamics(
                GaitState.FLIGHT, 0.5)),
            calc=self._calc,
            # The inputs only: the estimator and the QP of one tick share one
            # evaluation of both stance models.
            prerequisites_of_calc={self.all_input_ports_ticket()})

    @property
    def whole_body_dynamics(self) -> WholeBodyDynamics:
        return self._wbd

    def _calc(self, context: Context, output) -> None:
        self.num_calcs += 1
        output.set_value(as_tick_dynamics(self._step(
            self._wbd.planar, self._q.Eval(context), self._v.Eval(context),
            self._gait.Eval(context)[0], self._alpha.Eval(context)[0])))
