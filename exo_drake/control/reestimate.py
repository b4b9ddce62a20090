"""Offline whole-body estimates of the interaction torque from a trial log.

The paper evaluates every condition with the whole-body model (Appendix
A): the WECC estimator (eqs. 15-19) re-run on the logged q, q̇, gauges, gait
state, α and γ; on a WECC log it reproduces the online estimate exactly.
:func:`whole_body_estimate` with ``gamma=0.0`` (Fig. 10) or ``inertia``
``"none"`` (eq. 15), ``"measured"`` (zero-phase q̈) or ``"online"`` (the
controller's causal q̈). Needs ``joint_torque_measured`` (N, 4).
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from exo_drake.logs.metrics import joint_accelerations
from exo_drake.control.blocks.acceleration import acceleration_estimate
from exo_drake.control.blocks.estimator import estimate
from exo_drake.control.blocks.stance_dynamics import compute_tick_dynamics
from exo_drake.dynamics.whole_body import WholeBodyDynamics
from exo_drake.config.params import ExoParams


INERTIA = ("none", "measured", "online")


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
    out = np.empty((len(gs), 5))
    last = None
    for i in range(len(gs)):
        dyn = compute_tick_dynamics(wbd, q[i], v[i], gs[i], alpha[i])
        last = estimate(dyn, tau_j[i], float(gam[i]),
                        None if inertia == "none" else qdd[i],
                        last=last).tau_int
        out[i] = last
    return out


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
