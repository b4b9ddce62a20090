"""Offline re-estimation of the WECC interaction torque with γ = 0 (Fig. 10).

Section VI-C: "it is also possible to assume horizontal GRF to be near zero.
The effect of this assumption on the interaction torque estimation was
tested on the collected experimental data ... during WECC conditions." The
same is done here on a trial log: the controller's own estimator
(:func:`exo_drake.control.estimator.estimate`, eqs. 15-19, with the
controller's dynamics :func:`exo_drake.control.stance_dynamics.compute_tick_dynamics`)
is re-run on the logged q, q̇, strain-gauge torques, gait state and α with
γ = 0. γ enters only the double-stance solve (eq. 18), so single-stance
samples keep the logged estimate and only double-stance (and flight)
samples are recomputed; the difference between the two is then exactly the
effect of neglecting the horizontal GRF.

Needs the optional log key ``joint_torque_measured`` (N, 4).
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from exo_drake.params import ExoParams
from exo_drake.ports import GaitState


def estimate_with_gamma(log: Mapping[str, np.ndarray], params: ExoParams, *,
                        gamma: float = 0.0) -> np.ndarray:
    """(N, 5) WECC estimate of ``log`` with a fixed γ in double stance."""
    from exo_drake.control.estimator import estimate
    from exo_drake.control.stance_dynamics import compute_tick_dynamics
    from exo_drake.dynamics import WholeBodyDynamics

    if "joint_torque_measured" not in log:
        raise KeyError("estimate_with_gamma: the log has no "
                       "'joint_torque_measured' (strain-gauge torques)")
    wbd = WholeBodyDynamics(params)
    out = np.array(log["tau_int_estimate"], dtype=float, copy=True)
    gs = np.asarray(log["gait_state"], dtype=float)
    redo = np.flatnonzero(~np.isin(np.round(gs), [GaitState.LEFT_STANCE,
                                                   GaitState.RIGHT_STANCE]))
    last = None
    for i in redo:
        dyn = compute_tick_dynamics(wbd, log["q"][i], log["v"][i], gs[i],
                                    float(log["alpha"][i]))
        r = estimate(dyn, log["joint_torque_measured"][i], float(gamma),
                     last=last)
        out[i] = r.tau_int
        last = r.tau_int
    return out


def add_gamma0_estimate(log: dict, params: ExoParams) -> dict:
    """Set ``log["tau_int_estimate_gamma0"]`` (in place) and return ``log``."""
    log["tau_int_estimate_gamma0"] = estimate_with_gamma(log, params, gamma=0.0)
    return log
