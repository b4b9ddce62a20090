"""The compiled part of the cuffs' ground truth (:class:`~exo_drake.station.
cuffs.CuffGroundTruth`): the feet's airborne weights, α of eq. (8), the
planar chain and cuff kinematics, the bushing force law and the truth's
interaction torques in stance and flight coordinates, and the packed
``truth`` output (``TRUTH_PORTS`` in order) of one call."""

import math

import numpy as np

from exo_drake.dynamics.jit import C1, I1, R1, R2, Tuple, core, kernel
from exo_drake.ports import block_slices

# A footplate carrying less than this ground force [N] is off the ground;
# its human wrenches (strap, shoe) count fully in the interaction, and not
# at all once it carries twice this (linear between).
FOOT_ON_GROUND_FORCE = 20.0


@core
def _airborne_core(fl, fr):
    """:func:`airborne` of the plates' vertical forces fl, fr [N]."""
    return (min(max(2.0 - fl / FOOT_ON_GROUND_FORCE, 0.0), 1.0),
            min(max(2.0 - fr / FOOT_ON_GROUND_FORCE, 0.0), 1.0))


@core
def _alpha_core(fl, fr):
    """α of eq. (8) from the plates' vertical forces fl, fr [N] (0.5 when
    both carry less than 1 N together)."""
    fl, fr = max(fl, 0.0), max(fr, 0.0)
    return fl / (fl + fr) if fl + fr > 1.0 else 0.5


# The ground truth's sampled outputs, in the order of its state vector.
TRUTH_PORTS = {
    "tau_int_true": 5,        # user on exo, stance coords, α-blend (eq. 1, 5-8)
    "tau_int_joint_true": 5,  # felt at the joints
    "tau_int_fly_true": 7,    # flight coords (eq. 9)
    "alpha_true": 1,          # eq. (8) from the true GRF
    "cuff_wrench": 21,        # per cuff [Fx, Fz, My] on the exo
    "grf_true": 4,            # ground on the footplates
    "shoe_wrench": 6,         # per side [Fx, Fz, My] shoe on the footplate
}
TRUTH_SIZE = sum(TRUTH_PORTS.values())
_T = block_slices(TRUTH_PORTS.items())
# Their offsets, for the packing kernel (numba freezes module constants).
_T_TAU, _T_JOINT, _T_FLY, _T_ALPHA, _T_WRENCH, _T_GRF, _T_SHOE = (
    _T[name].start for name in TRUTH_PORTS)


@core
def _chain(x, z, th, vx, vz, w, q, qd, off):
    """A planar body (backpack / HAT) at (x, z), angle th, and its two legs
    (joints [LH, LK, LA, RH, RK, RA] at angles q, rates qd; off (6, 2)
    their offsets in the parent frame): per side s the link angles ang[s,
    lvl] and rates om[s, lvl] (level 0 body, 1 thigh, 2 shank, 3 foot),
    the joint points pts[s, j] and their velocities vel[s, j] (j = 0 the
    body's origin, 1 hip, 2 knee, 3 ankle). Angles about -y: a link at
    angle φ maps its (x, z) to (c x − s z, s x + c z), and a point r of it
    moves at φ̇ (−r_z, r_x) relative to the link origin."""
    ang = np.empty((2, 4))
    om = np.empty((2, 4))
    pts = np.empty((2, 4, 2))
    vel = np.empty((2, 4, 2))
    for s_ in range(2):
        k = 3 * s_
        ang[s_, 0], om[s_, 0] = th, w
        for lvl in range(3):
            ang[s_, lvl + 1] = ang[s_, lvl] + q[k + lvl]
            om[s_, lvl + 1] = om[s_, lvl] + qd[k + lvl]
        pts[s_, 0, 0], pts[s_, 0, 1] = x, z
        vel[s_, 0, 0], vel[s_, 0, 1] = vx, vz
        for j in range(3):
            c, sn = math.cos(ang[s_, j]), math.sin(ang[s_, j])
            rx = c * off[k + j, 0] - sn * off[k + j, 1]
            rz = sn * off[k + j, 0] + c * off[k + j, 1]
            pts[s_, j + 1, 0] = pts[s_, j, 0] + rx
            pts[s_, j + 1, 1] = pts[s_, j, 1] + rz
            vel[s_, j + 1, 0] = vel[s_, j, 0] - om[s_, j] * rz
            vel[s_, j + 1, 1] = vel[s_, j, 1] + om[s_, j] * rx
    return ang, om, pts, vel


@core
def _cuff_point(ang, om, pts, vel, s_, lvl, r):
    """World (x, z), velocity, angle and rate of the point r (x, z) of link
    ``lvl`` of side ``s_`` (s_ < 0: the body, level 0) of a :func:`_chain`."""
    if s_ < 0:
        s_, lvl = 0, 0
    phi, w = ang[s_, lvl], om[s_, lvl]
    c, sn = math.cos(phi), math.sin(phi)
    rx = c * r[0] - sn * r[1]
    rz = sn * r[0] + c * r[1]
    return (pts[s_, lvl, 0] + rx, pts[s_, lvl, 1] + rz,
            vel[s_, lvl, 0] - w * rz, vel[s_, lvl, 1] + w * rx, phi, w)


@core
def _bushing(px, pz, vx, vz, phi, w, w_mid, gains):
    """Drake's LinearBushingRollPitchYaw in the plane, on its frame C (the
    exo's) at Co, with equal x/z force constants: p (px, pz) = Co − Ao and
    its rate (vx, vz) in world, φ = the pitch of C relative to A (about
    -y) and its rate w, w_mid = the mean of the two frames' rates (frame B
    of the bushing is halfway between A and C). f = −k p − d (ṗ − w_mid ×
    p) (the rate of p in B); moment about -y at Co = −(k_t φ + d_t φ̇) +
    the moment of f at the midpoint of Ao and Co. Returns (fx, fz, m),
    world force and moment about -y."""
    k, d, kt, dt = gains[0], gains[1], gains[2], gains[3]
    dx = vx + w_mid * pz
    dz = vz - w_mid * px
    fx = -k * px - d * dx
    fz = -k * pz - d * dz
    # Lever from Co to the midpoint: -p/2; moment about -y of f there.
    m = -(kt * phi + dt * w) + (-0.5 * px) * fz - (-0.5 * pz) * fx
    return fx, fz, m


@core(inline=False)
def _truth_core(g, shoe, airborne, side, level, point, joint_off,
                person_off, gains):
    """Planar ground truth of :meth:`CuffGroundTruth.evaluate`.

    g: the gathered state, [0:7] the exo's flight coordinates [x0, z0, θ0,
    LH, LK, RH, RK], [7:14] their rates, [14:16] / [16:18] the ankles'
    angles / rates [left, right], [18:27] / [27:36] the person's
    PERSON_COORDS and rates; shoe (6): per side the shoe's [fx, fz, m] on
    the footplate (world force, moment about the world origin, about -y);
    airborne (2): per side the weight of that foot's human wrenches (strap
    and shoe) in the interaction, 1 with the footplate off the ground, 0
    on it; side (7): -1 backpack, 0 left, 1 right; level (7): 0 backpack,
    1 thigh, 2 shank, 3 foot; point (7, 2): cuff (x, z) in its link frame
    (the same on the person's segment); joint_off / person_off (6, 2): hip,
    knee, ankle offsets (x, z) in the parent link frame, left then right;
    gains (7, 4): per cuff [k, d, k_t, d_t]. Returns fly (7), stance_left
    (5), stance_right (5), wrench (21).
    """
    eq = np.empty(6)
    ed = np.empty(6)
    for s_ in range(2):
        eq[3 * s_], eq[3 * s_ + 1] = g[3 + 2 * s_], g[4 + 2 * s_]
        ed[3 * s_], ed[3 * s_ + 1] = g[10 + 2 * s_], g[11 + 2 * s_]
        eq[3 * s_ + 2], ed[3 * s_ + 2] = g[14 + s_], g[16 + s_]
    ang, om, pts, vel = _chain(g[0], g[1], g[2], g[7], g[8], g[9], eq, ed,
                               joint_off)
    pang, pom, ppts, pvel = _chain(g[18], g[19], g[20], g[27], g[28], g[29],
                                   g[21:27], g[30:36], person_off)
    obx, obz = g[0], g[1]
    fly = np.zeros(7)
    wrench = np.empty(21)
    # Per side: the foot's wrenches (strap and shoe) [fx, fz, θ0, hip, knee]:
    # the stance foot is part of the ground in the stance model.
    strap = np.zeros((2, 5))
    for i in range(9):
        if i < 7:
            s_, lvl = side[i], level[i]
            cx, cz, cvx, cvz, cphi, cw = _cuff_point(ang, om, pts, vel, s_,
                                                     lvl, point[i])
            ax, az, avx, avz, aphi, aw = _cuff_point(pang, pom, ppts, pvel,
                                                     s_, lvl, point[i])
            fx, fz, m = _bushing(cx - ax, cz - az, cvx - avx, cvz - avz,
                                 cphi - aphi, cw - aw, 0.5 * (aw + cw),
                                 gains[i])
            px, pz = cx, cz
            wrench[3 * i], wrench[3 * i + 1], wrench[3 * i + 2] = fx, fz, m
        else:  # the shoes, on the footplates: moment given about the origin
            s_, lvl = i - 7, 3
            fx, fz, m = shoe[3 * s_], shoe[3 * s_ + 1], shoe[3 * s_ + 2]
            px = pz = 0.0
        if lvl == 3:   # a human wrench on a footplate on the ground goes to it
            fx *= airborne[s_]
            fz *= airborne[s_]
            m *= airborne[s_]
        g0 = m + (px - obx) * fz - (pz - obz) * fx
        fly[0] += fx
        fly[1] += fz
        fly[2] += g0
        if s_ >= 0:
            k = 3 + 2 * s_
            gh = m + (px - pts[s_, 1, 0]) * fz - (pz - pts[s_, 1, 1]) * fx
            gk = 0.0
            if lvl >= 2:
                gk = m + (px - pts[s_, 2, 0]) * fz - (pz - pts[s_, 2, 1]) * fx
            fly[k] += gh
            fly[k + 1] += gk
            if lvl == 3:
                strap[s_, 0] += fx
                strap[s_, 1] += fz
                strap[s_, 2] += g0
                strap[s_, 3] += gh
                strap[s_, 4] += gk
    out = np.empty((2, 5))
    for s_ in range(2):
        k = 3 + 2 * s_
        gx = fly[0] - strap[s_, 0]
        gz = fly[1] - strap[s_, 1]
        for j in range(5):
            out[s_, j] = fly[2 + j]
        out[s_, 0] -= strap[s_, 2]
        out[s_, k - 2] -= strap[s_, 3]
        out[s_, k - 1] -= strap[s_, 4]
        ax, az = pts[s_, 3, 0], pts[s_, 3, 1]
        # Jₐᵀ g: the stance ankle A about the hip axis, hip and knee.
        out[s_, 0] -= (ax - obx) * gz - (az - obz) * gx
        out[s_, k - 2] -= (ax - pts[s_, 1, 0]) * gz - (az - pts[s_, 1, 1]) * gx
        out[s_, k - 1] -= (ax - pts[s_, 2, 0]) * gz - (az - pts[s_, 2, 1]) * gx
    return fly, out[0].copy(), out[1].copy(), wrench


_truth_kernel = kernel(
    Tuple((C1, C1, C1, C1))(R1, R1, R1, I1, I1, R2, R2, R2, R2))(_truth_core)


@core
def packed_truth_core(x, grf, shoe, gather, side, level, point, joint_off,
                      person_off, gains):
    """:meth:`CuffGroundTruth.packed`: the plant state ``x`` gathered
    (``gather``), :func:`_truth_core` with the feet's :func:`airborne`
    weights, α of eq. (8) and the ``TRUTH_PORTS`` in order, in one call."""
    g = np.empty(gather.shape[0])
    for i in range(gather.shape[0]):
        g[i] = x[gather[i]]
    air = np.empty(2)
    air[0], air[1] = _airborne_core(grf[1], grf[3])
    fly, st_l, st_r, wrench = _truth_core(g, shoe, air, side, level, point,
                                          joint_off, person_off, gains)
    alpha = _alpha_core(grf[1], grf[3])
    out = np.empty(TRUTH_SIZE)
    for j in range(5):
        out[_T_TAU + j] = alpha * st_l[j] + (1.0 - alpha) * st_r[j]
        out[_T_JOINT + j] = fly[2 + j]
    for j in range(7):
        out[_T_FLY + j] = fly[j]
    out[_T_ALPHA] = alpha
    for j in range(21):
        out[_T_WRENCH + j] = wrench[j]
    for j in range(4):
        out[_T_GRF + j] = grf[j]
    for j in range(6):
        out[_T_SHOE + j] = shoe[j]
    return out


# The truth's constants after (x, grf, shoe): CuffGroundTruth.constants.
PACKED_CONSTANTS = (I1, I1, I1, R2, R2, R2, R2)
_packed_kernel = kernel(C1(R1, R1, R1, *PACKED_CONSTANTS))(packed_truth_core)
