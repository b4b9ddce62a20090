"""The closed-chain QP: eq. 21's objective on the motion the feet allow
(a WECC option, not in the paper). In the stance model of the flat foot p,
over x = [q̈ (5), y (2), τ_motor (4)]:

    min ½ (q̈ − q̈*)ᵀ W (q̈ − q̈*) + ½ c W_c |C q̈ − d|² + ½ ε |τ|²
    s.t. (M_p + I_r) q̈ − Sᵀ τ − J_fᵀ B y = −b_p − g_p + τ_int,p − Sᵀ τ_fc
                                         + J_fᵀ (1 − w_f) L_f            (1, 2)
         ground force B y: 0 <= (B y)_z <= c G_max, |(B y)_x| <= μ (B y)_z
         eqs. 25-27

The other foot f is free (single stance: y = 0), pinned (both feet flat:
C = J_f, d = −J̇_f q̇) or pivoting about its toe or heel (a radial constraint
on the ankle, the force along the contact line), from the ankles' heights
(:func:`contact_core`); the contact weight c follows f's share of the
plates' load, and W = c diag(M_virt) + (1 − c) I. τ_int,p is the estimate
in p's stance model (:func:`~exo_drake.control.blocks.estimator.
estimate_split_core`). One implementation, :func:`problem_core`, solved by
:class:`~exo_drake.control.blocks.closed_chain_qp.ClosedChainSolver`; the
physical reasons and the design: docs/architecture.md, "The closed-chain
WECC".
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from exo_drake.config.controller import ClosedChainOptions
from exo_drake.config.params import ExoParams
from exo_drake.control.blocks.estimator import plate_airborne_core
from exo_drake.control.blocks.qp_problem import (RESULT_SIZE,
                                                 acceleration_bounds_core,
                                                 desired_acceleration_core,
                                                 finish_core,
                                                 torque_limit_core,
                                                 virtual_mass_diagonal)
from exo_drake.dynamics.jit import (B1, C1, C2, F8, I8, R1, R2, Tuple,
                                    config_array, core, kernel, record, types)
from exo_drake.dynamics.model import CONTACT_RADIUS

NQ, NJ = 5, 4
NX = 11                # q̈ (5), y (2), τ (4)
NC = 18                # constraint rows (ROWS)
# Constraint rows: dynamics (5), y_0 and y_1 boxes, the ground force's
# vertical component, its friction cone (2), the torque limits (4), the
# acceleration box (4).
ROWS = {"dynamics": slice(0, 5), "y0": 5, "y1": 6, "ground_z": 7,
        "friction": slice(8, 10), "torque": slice(10, 14),
        "qdd": slice(14, 18)}
FREE, PINNED, TOE, HEEL = 0, 1, 2, 3
MODES = ("free", "pinned", "toe", "heel")
_INF = 1e30
R3 = types.Array(F8, 3, "A", readonly=True)


class ClosedChainConfig(NamedTuple):
    """The numbers of the closed-chain QP (:meth:`from_params`)."""

    toe: float            # ankle to the toe contact's centre, along the sole [m]
    heel: float           # ankle to the heel contact's centre [m]
    ankle_height: float   # ankle above the contact centres, foot flat [m]
    rock_threshold: float  # ankle height difference of a rocking foot [m]
    contact_share: float  # plate share at which a contact is fully on
    contact_weight: float  # W_c of the soft contact [kg m² / (m/s²)² ...]
    effort_weight: float  # ε [1/(N m)² in units of the objective]
    friction: float       # μ of the ground force's cone
    ground_max: float     # N, upper bound of a full contact's ground force
    m_virt_single: np.ndarray  # Table IV, single stance (5)
    m_virt_double: np.ndarray  # double stance, scaled (5)
    rotor: float          # I_r on the joint diagonal of eq. 24 [kg m²]
    torque_max: float
    power_max: float
    velocity_max: float
    dt: float

    @classmethod
    def from_params(cls, params: ExoParams,
                    options: ClosedChainOptions | None = None, *,
                    include_rotor_inertia: bool = True
                    ) -> "ClosedChainConfig":
        """The QP's numbers from the (checked) ``params`` and ``options``
        (a checked :class:`~exo_drake.config.controller.ClosedChainOptions`,
        default its defaults)."""
        o = options if options is not None else ClosedChainOptions()
        g, lim = params.geometry, params.limits
        return cls(
            float(g.toe_forward), float(g.heel_back),
            float(g.ankle_height - CONTACT_RADIUS), float(o.rock_threshold),
            float(o.contact_share), float(o.contact_weight),
            float(o.effort_weight), float(o.friction), float(o.ground_max),
            config_array(virtual_mass_diagonal(params.virtual_mass_single)),
            config_array(o.double_stance_mass_scale * virtual_mass_diagonal(
                params.virtual_mass_double)),
            float(params.drive.apparent_inertia
                  if include_rotor_inertia else 0.0),
            float(lim.torque_max), float(lim.power_max),
            float(lim.velocity_max), float(params.control_period))


CLOSED_CHAIN_T = record(ClosedChainConfig, m_virt_single=1, m_virt_double=1)


@core
def pivot_core(dz, threshold, lead_left, left_heavier):
    """The pivot foot (True = left) and the contact mode of a double stance
    whose trailing ankle is ``dz`` above the leading one: the trailing
    foot's toe above ``threshold``, the leading foot's heel below
    ``-threshold``, else the heavier foot pinned. (One return per mode:
    the mode is then an int, not one of three literals that numba's
    ahead-of-time compilation of the inlined caller failed to unify.)"""
    if dz > threshold:                         # trailing foot on its toe
        return lead_left, TOE
    if dz < -threshold:                        # leading foot on its heel
        return not lead_left, HEEL
    return left_heavier, PINNED


@core
def contact_core(cfg, state, ankles, grf):
    """(p is the left foot, the other foot's mode, e (2), r [m], c) for the
    ankles' [x, z] relative to the hip axis (2, 2: left, right) and the
    plates' forces (module docstring). e and r only for a pivot (zeros
    otherwise). The contact follows the plates, not the gait state
    (``state``, unused): the state machine's F_lim and 150 ms debounce call
    a trailing foot still carrying 20 % of the load single stance, and a
    QP that took it for a swing leg pushed it into the ground (80 Nm)."""
    e = np.zeros(2)
    r = 0.0
    fl, fr = max(grf[1], 0.0), max(grf[3], 0.0)
    tot = fl + fr
    if fl <= 0.0 or fr <= 0.0 or tot <= 1.0:    # one foot (or none) loaded
        return fl >= fr, FREE, e, r, 0.0
    lead_left = ankles[0, 0] > ankles[1, 0]
    il = 0 if lead_left else 1
    dz = ankles[1 - il, 1] - ankles[il, 1]     # trailing above leading
    left, mode = pivot_core(dz, cfg.rock_threshold, lead_left, fl >= fr)
    ip = 0 if left else 1
    share = (fr if left else fl) / max(tot, 1.0)
    c = min(1.0, share / cfg.contact_share)
    if mode == TOE or mode == HEEL:
        h = ankles[ip, 1] - cfg.ankle_height   # the contact centres' line
        r = math.hypot(cfg.toe if mode == TOE else cfg.heel,
                       cfg.ankle_height)
        dzc = ankles[1 - ip, 1] - h
        if dzc >= r:                           # the contact is off the ground
            return left, FREE, np.zeros(2), 0.0, 0.0
        dx = math.sqrt(r * r - dzc * dzc)
        if mode == HEEL:
            dx = -dx
        e[0], e[1] = -dx / r, dzc / r
    return left, mode, e, r, c


@core
def problem_core(cfg, state, v, S, J, ankles, accel, tau_hat, tau_ls,
                 tau_rs, tau_des, tau_f, grf, load):
    """The QP's data for one tick (module docstring): (P (11, 11) upper
    triangle, q (11), A (18, 11), l (18), u (18), info [p left (0/1), mode,
    c], g_p (5), τ limits (4)). ``S``, ``J``: both stance models and the
    free-ankle Jacobians (stance_set_core); ``ankles``, ``accel``: the
    ankles' positions and accelerations at q̈ = 0 (ankle_terms_core);
    ``tau_hat``: the estimate eq. 21 uses, ``tau_ls``/``tau_rs``: it in
    each stance model; ``load``: the person's load on each plate (4; zeros
    without load cells)."""
    left, mode, e, r, c = contact_core(cfg, state, ankles, grf)
    k = 0 if left else 1
    bp, gp = S[k, 25:30], S[k, 30:35]
    Jf = J[k]
    f = 1 - k                                   # the other foot
    af = np.empty(2)
    for i in range(2):
        af[i] = accel[f, i] - accel[k, i]
    tau_p = tau_ls if left else tau_rs
    # Table IV's single-stance masses without a contact, the double-stance
    # ones (scaled) with a full one, blended by c between them.
    mv = np.empty(5)
    for i in range(5):
        mv[i] = c * cfg.m_virt_double[i] + (1.0 - c) * cfg.m_virt_single[i]
    qs = desired_acceleration_core(tau_hat, tau_des, mv)
    wf = 1.0 - plate_airborne_core(grf[2 * f + 1])
    Lf = np.empty(2)
    for i in range(2):
        Lf[i] = wf * load[2 * f + i]
    # B: the ground force's basis (pin: I; pivot: [e, e_perp])
    B = np.zeros((2, 2))
    if mode == TOE or mode == HEEL:
        B[0, 0], B[1, 0] = e[0], e[1]
        B[0, 1], B[1, 1] = -e[1], e[0]
    else:
        B[0, 0], B[1, 1] = 1.0, 1.0
    P = np.zeros((NX, NX))
    q = np.zeros(NX)
    for i in range(5):
        w = c * mv[i] + (1.0 - c)        # c = 0 in the free mode
        P[i, i] = w
        q[i] = -w * qs[i]
    for i in range(4):
        P[7 + i, 7 + i] = cfg.effort_weight
    P[5, 5] = P[6, 6] = 1e-8
    if mode != FREE:
        C = np.zeros((2, 5))
        d = np.zeros(2)
        if mode == PINNED:
            for j in range(5):
                C[0, j], C[1, j] = Jf[0, j], Jf[1, j]
            d[0], d[1] = -af[0], -af[1]
        else:
            vf0 = vf1 = 0.0
            for j in range(5):
                C[0, j] = e[0] * Jf[0, j] + e[1] * Jf[1, j]
                vf0 += Jf[0, j] * v[j]
                vf1 += Jf[1, j] * v[j]
            vr = e[0] * vf0 + e[1] * vf1
            vt0, vt1 = vf0 - e[0] * vr, vf1 - e[1] * vr
            d[0] = -(e[0] * af[0] + e[1] * af[1]) - (vt0 * vt0 + vt1 * vt1) / r
        wc = cfg.contact_weight * c
        for i in range(5):
            for j in range(5):
                P[i, j] += wc * (C[0, i] * C[0, j] + C[1, i] * C[1, j])
            q[i] -= wc * (C[0, i] * d[0] + C[1, i] * d[1])
    A = np.zeros((NC, NX))
    lo = np.zeros(NC)
    hi = np.zeros(NC)
    rotor = cfg.rotor
    for i in range(5):
        for j in range(5):
            A[i, j] = S[k, 5 * i + j]
        if i > 0:
            A[i, i] += rotor
            A[i, 6 + i] = -1.0                  # −Sᵀ τ
        for m in range(2):                      # −J_fᵀ B y
            A[i, 5 + m] = -(Jf[0, i] * B[0, m] + Jf[1, i] * B[1, m])
        rhs = -bp[i] - gp[i] + tau_p[i] + Jf[0, i] * Lf[0] + Jf[1, i] * Lf[1]
        if i > 0:
            rhs -= tau_f[i - 1]
        lo[i] = hi[i] = rhs
    A[5, 5] = 1.0
    A[6, 6] = 1.0
    if mode == FREE:
        lo[5] = hi[5] = lo[6] = hi[6] = 0.0
    else:
        lo[5], hi[5] = -_INF, _INF
        if mode == PINNED:
            lo[6], hi[6] = -_INF, _INF
    for m in range(2):                          # (B y)_z
        A[7, 5 + m] = B[1, m]
        A[8, 5 + m] = B[0, m] - cfg.friction * B[1, m]
        A[9, 5 + m] = -B[0, m] - cfg.friction * B[1, m]
    if mode == FREE:
        lo[7], hi[7] = -_INF, _INF
    else:
        lo[7], hi[7] = 0.0, c * cfg.ground_max
    lo[8] = lo[9] = -_INF
    hi[8] = hi[9] = 0.0 if mode == PINNED else _INF
    lim = torque_limit_core(v[1:], cfg.torque_max, cfg.power_max)
    qlo, qhi = acceleration_bounds_core(v[1:], cfg.velocity_max, cfg.dt)
    for j in range(4):
        A[10 + j, 7 + j] = 1.0
        lo[10 + j], hi[10 + j] = -lim[j], lim[j]
        A[14 + j, 1 + j] = 1.0
        lo[14 + j], hi[14 + j] = qlo[j], qhi[j]
    info = np.empty(3)
    info[0] = 1.0 if left else 0.0
    info[1] = float(mode)
    info[2] = c
    return P, q, A, lo, hi, info, gp.copy(), lim, qs


@kernel(Tuple((C2, C1, C2, C1, C1, C1, C1, C1, C1))(
    CLOSED_CHAIN_T, I8, R1, R2, R3, R2, R2, R1, R1, R1, R1, R1, R1, R1))
def closed_chain_problem(cfg, state, v, S, J, ankles, accel, tau_hat, tau_ls,
                         tau_rs, tau_des, tau_f, grf, load):
    """Kernel of :func:`problem_core`."""
    return problem_core(cfg, state, v, S, J, ankles, accel, tau_hat, tau_ls,
                        tau_rs, tau_des, tau_f, grf, load)


# One tick's problem as one vector (the fused tick's step, pack_core):
# [used load cells (1), P (121, row-major), q (11), A (198, row-major),
#  l (18), u (18), info (3), g_p (5), τ limits (4), q̈* (5), τ_fc (4)].
_SIZES = (("used", 1), ("P", NX * NX), ("q", NX), ("A", NC * NX), ("l", NC),
          ("u", NC), ("info", 3), ("g", 5), ("lim", 4), ("qs", 5),
          ("tau_f", 4))
STEP = {}
_i = 0
for _name, _n in _SIZES:
    STEP[_name] = slice(_i, _i + _n)
    _i += _n
STEP_SIZE = _i
_P0, _Q0, _A0, _L0, _U0 = (STEP[n].start for n in ("P", "q", "A", "l", "u"))
_I0, _G0, _M0, _S0, _F0 = (STEP[n].start for n in ("info", "g", "lim", "qs",
                                                    "tau_f"))


@core
def pack_core(used, P, q, A, lo, hi, info, gp, lim, qs, tau_f):
    """The problem of :func:`problem_core` and the friction compensation as
    one step vector (``STEP``)."""
    out = np.empty(STEP_SIZE)
    out[0] = 1.0 if used else 0.0
    for i in range(NX):
        for j in range(NX):
            out[_P0 + NX * i + j] = P[i, j]
        out[_Q0 + i] = q[i]
    for i in range(NC):
        for j in range(NX):
            out[_A0 + NX * i + j] = A[i, j]
        out[_L0 + i] = lo[i]
        out[_U0 + i] = hi[i]
    for i in range(3):
        out[_I0 + i] = info[i]
    for i in range(5):
        out[_G0 + i] = gp[i]
        out[_S0 + i] = qs[i]
    for i in range(4):
        out[_M0 + i] = lim[i]
        out[_F0 + i] = tau_f[i]
    return out


class ClosedChainProblem(NamedTuple):
    """A step vector's parts (:func:`unpack`)."""

    used_load_cells: bool
    P: np.ndarray
    q: np.ndarray
    A: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    left: bool          # the pinned foot p is the left one
    mode: int           # the other foot's contact (MODES)
    contact: float      # its weight c
    g: np.ndarray       # g_p (5): the safe command's gravity
    lim: np.ndarray     # τ limits (4)
    qdd_star: np.ndarray
    tau_f: np.ndarray


def unpack(step: np.ndarray) -> ClosedChainProblem:
    """:class:`ClosedChainProblem` views of a step vector."""
    info = step[STEP["info"]]
    return ClosedChainProblem(
        bool(step[0] > 0.5), step[STEP["P"]].reshape(NX, NX), step[STEP["q"]],
        step[STEP["A"]].reshape(NC, NX), step[STEP["l"]], step[STEP["u"]],
        bool(info[0] > 0.5), int(info[1]), float(info[2]), step[STEP["g"]],
        step[STEP["lim"]], step[STEP["qs"]], step[STEP["tau_f"]])


@kernel(C1(R1, B1, I8, R1, R1, R1, R1))
def closed_chain_finish(qs, success, status, x, lim, g, tau_f):
    """The result vector (qp_problem.RESULT_SIZE: τ, q̈, q̈*, status,
    fault, flags) of a solve: its τ and q̈ clipped, or the safe command
    (qp_problem.finish_core)."""
    res = np.zeros(RESULT_SIZE)
    for i in range(5):
        res[9 + i] = qs[i]
    xx = np.empty(9)
    for i in range(5):
        xx[i] = x[i]
    for j in range(4):
        xx[5 + j] = x[7 + j]
    finish_core(res, success, status, xx, lim, g, tau_f)
    return res
