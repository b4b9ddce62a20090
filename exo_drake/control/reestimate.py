"""Offline whole-body estimates of the interaction torque from a trial log.

The paper evaluates every condition with the whole-body model (Appendix
A): the WECC estimator (eqs. 15-19) re-run on the logged q, q̇, gauges, gait
state, α and γ; on a WECC log it reproduces the online estimate exactly.
:func:`whole_body_estimate` with ``gamma=0.0`` (Fig. 10) or ``inertia``
``"none"`` (eq. 15), ``"measured"`` (zero-phase q̈) or ``"online"`` (the
controller's causal q̈). Needs ``joint_torque_measured`` (N, 4). The
ticks run in one kernel, :func:`whole_body_estimate_core`, calling the
controller's own step functions (``tick_dynamics_core``, ``estimate_core``)
in the order the estimator block calls them tick by tick.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from exo_drake.logs.metrics import joint_accelerations
from exo_drake.control.blocks.acceleration import acceleration_estimate
from exo_drake.control.blocks.estimator import (ESTIMATOR_T, EstimatorConfig,
                                                estimate_core)
from exo_drake.control.blocks.stance_dynamics import tick_dynamics_core
from exo_drake.dynamics.jit import C2, R1, R2, kernel
from exo_drake.dynamics.kernels import PLANAR_T, S_B, S_G, S_M
from exo_drake.dynamics.whole_body import WholeBodyDynamics
from exo_drake.config.params import ExoParams


INERTIA = ("none", "measured", "online")


@kernel(C2(PLANAR_T, ESTIMATOR_T, R2, R2, R2, R1, R1, R1, R2))
def whole_body_estimate_core(model, cfg, q, v, tau_j, gs, alpha, gam, qdd):
    """(N, 5) estimates of the ticks of a log: per tick the stance dynamics
    of the logged gait state and α (eqs. 4-8), then the estimate (eqs.
    15-19) from the gauges τ_j, γ, q̈ (used if ``cfg.use_qdd``) and the
    previous tick's estimate (zero before the first)."""
    n = q.shape[0]
    out = np.empty((n, 5))
    last = np.zeros(5)
    for i in range(n):
        # (every output named: numba's ahead-of-time typing cannot unify
        # one ``_`` assigned arrays of two shapes)
        state, a, valid, m, b, g, S, J = tick_dynamics_core(
            model, q[i], v[i], gs[i], alpha[i])
        tau, fault = estimate_core(cfg, state, a, valid,
                                   S[0, S_M].reshape((5, 5)), S[0, S_B],
                                   S[0, S_G], S[1, S_M].reshape((5, 5)),
                                   S[1, S_B], S[1, S_G], J[0], J[1],
                                   tau_j[i], gam[i], qdd[i], last)
        out[i] = tau
        last = tau
    return out


def whole_body_estimate(log: Mapping[str, np.ndarray], params: ExoParams, *,
                        gamma: float | None = None, inertia: str = "none",
                        dynamics: WholeBodyDynamics | None = None
                        ) -> np.ndarray:
    """(N, 5) WECC estimate (eqs. 15-19) of ``log`` with the logged gait
    state and α, the logged γ (``gamma=None``) or a fixed one, and the
    inertial term of ``inertia`` (module docstring)."""
    if inertia not in INERTIA:
        raise ValueError(f"inertia: must be one of {list(INERTIA)}, "
                         f"got {inertia!r}")
    if "joint_torque_measured" not in log:
        raise KeyError("whole_body_estimate: the log has no "
                       "'joint_torque_measured' (strain-gauge torques)")
    wbd = dynamics if dynamics is not None else WholeBodyDynamics(params)
    q, v = np.asarray(log["q"], float), np.asarray(log["v"], float)
    tau_j = np.asarray(log["joint_torque_measured"], float)
    gs = np.asarray(log["gait_state"], float)
    alpha = np.asarray(log["alpha"], float)
    gam = (np.asarray(log["gamma"], float) if gamma is None
           else np.full(len(gs), float(gamma)))
    if inertia == "measured":
        qdd = joint_accelerations(log["t"], v)
    elif inertia == "online":
        qdd = acceleration_estimate(v, params.control_period)
    else:
        qdd = np.zeros((len(gs), 5))
    cfg = EstimatorConfig.make(use_acceleration=inertia != "none")
    return whole_body_estimate_core(wbd.planar, cfg, q, v, tau_j, gs, alpha,
                                    gam, np.asarray(qdd, float))


def add_whole_body_estimate(log: dict, params: ExoParams) -> dict:
    """Set ``log["tau_int_estimate_wb"]`` (in place) and return ``log``."""
    log["tau_int_estimate_wb"] = whole_body_estimate(log, params)
    return log


def add_inertia_estimate(log: dict, params: ExoParams) -> dict:
    """Set ``log["tau_int_estimate_wb_inertia"]`` (in place): the whole-body
    estimate with the measured inertial term (``inertia="measured"``)."""
    log["tau_int_estimate_wb_inertia"] = whole_body_estimate(
        log, params, inertia="measured")
    return log


def add_gamma0_estimate(log: dict, params: ExoParams) -> dict:
    """Set ``log["tau_int_estimate_gamma0"]`` (in place) and return ``log``."""
    log["tau_int_estimate_gamma0"] = whole_body_estimate(log, params, gamma=0.0)
    return log
