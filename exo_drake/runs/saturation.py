"""Ticks at the motor limit and whether the motion needed them
(``metrics.json``'s ``saturated_ticks``, ``saturated_ticks_needed``,
``saturated_ticks_double_stance``): :func:`saturation_counts`, with the
closed chain's best command in double stance
(:func:`closed_chain_command`)."""

from __future__ import annotations

import numpy as np

from exo_drake.config.params import ExoParams
from exo_drake.dynamics.kernels import planar_flight
from exo_drake.dynamics.whole_body import WholeBodyDynamics
from exo_drake.ports import GaitState


def saturation_counts(log: dict, torque_max: float,
                      params: ExoParams | None = None
                      ) -> tuple[int, int, int]:
    """(ticks with a motor command at ±``torque_max``, those of them at
    which the motion itself needs more, those of them in double stance).

    "Needed" asks whether a command within the limit would have removed the
    true interaction error with the motion unchanged:

    * single stance and flight (the open chain; eqs. 1 and 21): the
      transparent command τ_motor + τ_int_true − τ_int* on a joint at the
      limit is beyond it with the same sign (unique: rows 1-4 of eq. 1);
    * double stance (the logged gait state; both ankles on the ground, a
      closed chain with 3 degrees of freedom): the transparent command is
      not unique. In flight coordinates (eq. 9) the same motion with the
      person's wrench τ_fly replaced by τ_int* needs Sᵀ Δτ = τ_fly − τ_int*
      − J_Lᵀ δ_L − J_Rᵀ δ_R for some change δ of the two ankle forces; the
      three base rows leave a one-parameter family (the co-contraction
      direction of the closed chain, Section II-B), and the tick counts as
      needed when even its best member, min over it of max_j |τ_motor,j +
      Δτ_j|, is at the limit. The ground forces are left free there (no
      friction cone), so this count is what the motion certainly needs.
      It takes the logged ``tau_int_fly_true`` and the exo's kinematics
      (``params``, subject-fitted); a log without the key counts no double
      stance tick as needed.
    """
    if not len(log["t"]):
        return 0, 0, 0
    u = np.asarray(log["motor_torque"])
    at = np.abs(u) >= torque_max - 1e-6
    ideal = u + np.asarray(log["tau_int_true"])[:, 1:] \
        - np.asarray(log["tau_int_desired"])[:, 1:]
    needed = at & (np.sign(ideal) == np.sign(u)) \
        & (np.abs(ideal) >= torque_max - 1e-6)
    sat = np.any(at, axis=1)
    ds = (np.round(np.asarray(log.get("gait_state", np.zeros(len(u))),
                              dtype=float)) == GaitState.DOUBLE_STANCE)
    need = np.any(needed, axis=1) & ~ds
    ds_sat = np.flatnonzero(sat & ds)
    if ds_sat.size and "tau_int_fly_true" in log:
        model = WholeBodyDynamics(params if params is not None
                                  else ExoParams()).planar
        for k in ds_sat:
            best = closed_chain_command(
                model, np.asarray(log["q"][k], float), u[k],
                np.asarray(log["tau_int_fly_true"][k], float),
                np.asarray(log["tau_int_desired"][k], float))
            need[k] = np.max(np.abs(best)) >= torque_max - 1e-6
    return (int(np.count_nonzero(sat)), int(np.count_nonzero(need)),
            int(ds_sat.size))


def closed_chain_command(model, q: np.ndarray, tau_motor: np.ndarray,
                         tau_fly: np.ndarray, tau_desired: np.ndarray
                         ) -> np.ndarray:
    """The motor command (4) closest to zero in the max norm that keeps the
    motion of a double-stance tick with the person's wrench ``tau_fly``
    (7, flight coordinates) replaced by ``tau_desired`` (5, stance
    coordinates: its joint rows, the backpack row's entry on θ0), the two
    ankle forces free (:func:`saturation_counts`). ``model``: the planar
    model (:attr:`WholeBodyDynamics.planar`), ``q`` = [θ0, joints]."""
    _, _, _, JL, JR, _, _ = planar_flight(model, q, np.zeros(5))
    J = np.vstack([JL[[0, 2]], JR[[0, 2]]])      # 4x7: [δ_L; δ_R] -> force
    r = np.asarray(tau_fly, float).copy()
    r[2:] -= tau_desired
    # Base rows: J[:, :3]ᵀ δ = r[:3] (3 equations, 4 unknowns).
    A = J[:, :3].T
    d0 = np.linalg.lstsq(A, r[:3], rcond=None)[0]
    n = np.linalg.svd(A)[2][-1]                  # its null direction
    a = tau_motor + r[3:] - J[:, 3:].T @ d0      # τ'(s) = a + s c
    c = -J[:, 3:].T @ n
    return a + minimax_step(a, c) * c


def minimax_step(a: np.ndarray, c: np.ndarray) -> float:
    """The s minimising max_j |a_j + s c_j| (the smallest |s| among
    minimisers; 0 when c = 0). The function is the upper envelope of the
    lines ±(a_j + s c_j), convex, so its minimum lies where a rising line
    meets a falling one: each such crossing is a candidate, the best is
    taken. Exact, where a linear program (scipy's HiGHS, used before) meets
    it to its tolerance; and HiGHS's code was 8.5 MB of a trial's memory
    at its peak, the metrics (docs/performance.md, "A trial without
    numba")."""
    slope = np.r_[c, -c]
    offset = np.r_[a, -a]
    up, down = slope > 0, slope < 0
    if not up.any():
        return 0.0
    mu, bu = slope[up][:, None], offset[up][:, None]
    md, bd = slope[down][None, :], offset[down][None, :]
    cand = np.unique(((bd - bu) / (mu - md)).ravel())
    value = np.max(np.abs(a[None, :] + cand[:, None] * c[None, :]), axis=1)
    best = cand[value <= value.min()]
    return float(best[np.argmin(np.abs(best))])
