"""Compiled kernels of the controller's planar model (numba).

:func:`planar_flight_core` evaluates the flight model (eq. 9) of the 5 links
by a planar recursion; :func:`project_core` projects it to both stance
models (eq. 1) through each ankle constraint; :func:`blend_core` is the
double-stance interpolation of eqs. 4-7. The links are
:class:`PlanarModel`'s, the ones the Drake flight plant is built from, with
its gravity; every joint turns about −y. With Jc a CoM's Jacobian,
M = Σ m Jcᵀ Jc + I eᵀ e, b = Σ m Jcᵀ (J̇c v), τ_g = −Σ m g Jc,z. Tested
against the Drake plants (tests/test_dynamics.py); the recursion in full:
docs/architecture.md, "Conventions and the model".
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from exo_drake.dynamics.jit import (C1, C2, C3, F8, R1, R2, Tuple, core,
                                    kernel, record, types)


class PlanarModel(NamedTuple):
    """The five links of the flight model (bodies: backpack, left thigh,
    left shank, right thigh, right shank) as arrays for the kernels."""

    parent: np.ndarray   # int64 (5,): parent body, −1 for the backpack
    offset: np.ndarray   # (5, 2): joint position in the parent's frame [m]
    mass: np.ndarray     # (5,) [kg]
    com: np.ndarray      # (5, 2): CoM in the body frame [m]
    inertia: np.ndarray  # (5,): about the CoM [kg m^2]
    ankle: np.ndarray    # (2, 2): left / right ankle on bodies 2 / 4 [m]
    g0: float            # gravity [m/s^2]


PLANAR_T = record(PlanarModel,
                  parent=types.Array(types.int64, 1, "C"),
                  offset=2, mass=1, com=2,
                  inertia=1, ankle=2)


# The packed stance set of :func:`stance_set_core`, per side (row S[0]: left
# stance, S[1]: right stance): M row-major, b, g.
S_M, S_B, S_G = slice(0, 25), slice(25, 30), slice(30, 35)
STANCE_SET_SIZE = 35

@core(inline=False)
def point_terms_core(b, px, pz, parent, o, om, J, acc):
    """Jacobian (into J: 2 x (2 + bodies), the base's x and z, then one
    column per body's joint) and q̈ = 0 acceleration (into acc) of the point
    (px, pz) of body b (module docstring); ``o``: the joints' positions,
    ``om``: the bodies' absolute rates. Also the fixed-base chains of
    :mod:`exo_drake.dynamics.simplified` (their base columns unused)."""
    J[:, :] = 0.0
    J[0, 0] = 1.0
    J[1, 1] = 1.0
    acc[0] = 0.0
    acc[1] = 0.0
    tx, tz = px, pz          # end of the segment carried by body k
    k = b
    while k >= 0:
        dx, dz = px - o[k, 0], pz - o[k, 1]
        J[0, 2 + k] = -dz
        J[1, 2 + k] = dx
        w2 = om[k] * om[k]
        acc[0] -= w2 * (tx - o[k, 0])
        acc[1] -= w2 * (tz - o[k, 1])
        tx, tz = o[k, 0], o[k, 1]
        k = parent[k]


@core(inline=False)
def chain_core(model, q, v):
    """The bodies' absolute angles phi, rates om and joint positions o
    (5, 2) at q_fly = [0, 0, q], v_fly = [0, 0, v] (module docstring)."""
    parent, offset = model.parent, model.offset
    nb = 5
    phi = np.empty(nb)
    om = np.empty(nb)
    o = np.zeros((nb, 2))
    for b in range(nb):
        p = parent[b]
        phi_p = phi[p] if p >= 0 else 0.0
        om_p = om[p] if p >= 0 else 0.0
        ox = o[p, 0] if p >= 0 else 0.0
        oz = o[p, 1] if p >= 0 else 0.0
        c, s = np.cos(phi_p), np.sin(phi_p)
        o[b, 0] = ox + c * offset[b, 0] - s * offset[b, 1]
        o[b, 1] = oz + s * offset[b, 0] + c * offset[b, 1]
        phi[b] = phi_p + q[b]
        om[b] = om_p + v[b]
    return phi, om, o


@core(inline=False)
def ankle_terms_core(model, q, v):
    """Both ankles' [x, z] relative to the hip axis, A (2, 2), and their
    accelerations with q̈ = 0 and the hip axis at rest, a (2, 2) (rows
    left, right): the free ankle's J̇ q̇ of a stance model is a_free −
    a_stance (the contact constraints of the closed-chain QP)."""
    phi, om, o = chain_core(model, q, v)
    J = np.zeros((2, 7))
    acc = np.zeros(2)
    A = np.empty((2, 2))
    a = np.empty((2, 2))
    for side in range(2):
        b = 2 + 2 * side
        c, s = np.cos(phi[b]), np.sin(phi[b])
        px = o[b, 0] + c * model.ankle[side, 0] - s * model.ankle[side, 1]
        pz = o[b, 1] + s * model.ankle[side, 0] + c * model.ankle[side, 1]
        point_terms_core(b, px, pz, model.parent, o, om, J, acc)
        A[side, 0], A[side, 1] = px, pz
        a[side, 0], a[side, 1] = acc[0], acc[1]
    return A, a


@core(inline=False)
def planar_flight_core(model, q, v):
    """The flight terms (module docstring; coordinate k of body b is
    2 + b): (M_f, b_f, τ_g, J_L, J_R, a_L, a_R)."""
    parent, mass, com = model.parent, model.mass, model.com
    inertia, ankle, g0 = model.inertia, model.ankle, model.g0
    nb = 5
    phi, om, o = chain_core(model, q, v)
    M = np.zeros((7, 7))
    bias = np.zeros(7)
    tau_g = np.zeros(7)
    J = np.zeros((2, 7))
    acc = np.zeros(2)
    e = np.zeros(7)
    for b in range(nb):
        c, s = np.cos(phi[b]), np.sin(phi[b])
        px = o[b, 0] + c * com[b, 0] - s * com[b, 1]
        pz = o[b, 1] + s * com[b, 0] + c * com[b, 1]
        point_terms_core(b, px, pz, parent, o, om, J, acc)
        e[:] = 0.0
        k = b
        while k >= 0:
            e[2 + k] = 1.0
            k = parent[k]
        m, inert = mass[b], inertia[b]
        for i in range(7):
            for j in range(7):
                M[i, j] += m * (J[0, i] * J[0, j] + J[1, i] * J[1, j]) \
                    + inert * e[i] * e[j]
            bias[i] += m * (J[0, i] * acc[0] + J[1, i] * acc[1])
            tau_g[i] -= m * g0 * J[1, i]
    JJ = np.zeros((2, 3, 7))
    aa = np.zeros((2, 3, 1))
    for side in range(2):
        b = 2 + 2 * side
        c, s = np.cos(phi[b]), np.sin(phi[b])
        px = o[b, 0] + c * ankle[side, 0] - s * ankle[side, 1]
        pz = o[b, 1] + s * ankle[side, 0] + c * ankle[side, 1]
        point_terms_core(b, px, pz, parent, o, om, J, acc)
        for j in range(7):
            JJ[side, 0, j] = J[0, j]
            JJ[side, 2, j] = J[1, j]
        aa[side, 0, 0] = acc[0]
        aa[side, 2, 0] = acc[1]
    return M, bias, tau_g, JJ[0].copy(), JJ[1].copy(), aa[0].copy(), \
        aa[1].copy()


@core(inline=False)
def project_core(M, b, tau_g, J_L, J_R, a_L, a_R):
    """The projection of the flight terms to both stance models.

    Inputs in flight (Drake = q_fly) coordinates: M_f, b_f, τ_g =
    CalcGravityGeneralizedForces (= −g_f), the 3x7 ankle Jacobians and the
    3x1 ankle bias accelerations (rows x, y, z; y unused). With J the
    θ-columns of the [x, z] rows and T = [−J; I]:

        (M_f T)[r, j] = M[r, 2+j] − M[r, 0] J[0, j] − M[r, 1] J[1, j]
        M_s = Tᵀ (M_f T),  b_s = Tᵀ (b_f + M_f a),  a = [−J̇v; 0],
        g_s = Tᵀ g_f = −Tᵀ τ_g

    Returns S (2, 35): per side (0 = left stance) [M_s row-major (25),
    b_s (5), g_s (5)], M_s symmetrised; and J (2, 2, 5): [J_R − J_L,
    J_L − J_R] (the free-ankle Jacobians J_r,ls and J_l,rs).
    """
    S = np.empty((2, STANCE_SET_SIZE))
    Jfree = np.empty((2, 2, 5))
    MT = np.empty((7, 5))
    rhs = np.empty(7)
    Ms = np.empty((5, 5))
    for s in range(2):
        J = J_L if s == 0 else J_R
        a = a_L if s == 0 else a_R
        for r in range(7):
            for j in range(5):
                MT[r, j] = (M[r, 2 + j] - M[r, 0] * J[0, 2 + j]
                            - M[r, 1] * J[2, 2 + j])
            rhs[r] = b[r] - M[r, 0] * a[0, 0] - M[r, 1] * a[2, 0]
        for i in range(5):
            jx, jz = J[0, 2 + i], J[2, 2 + i]
            for j in range(5):
                Ms[i, j] = MT[2 + i, j] - jx * MT[0, j] - jz * MT[1, j]
            S[s, S_B.start + i] = rhs[2 + i] - jx * rhs[0] - jz * rhs[1]
            S[s, S_G.start + i] = -(tau_g[2 + i] - jx * tau_g[0]
                                    - jz * tau_g[1])
        for i in range(5):
            for j in range(5):
                S[s, 5 * i + j] = 0.5 * (Ms[i, j] + Ms[j, i])
    for j in range(5):
        Jfree[0, 0, j] = J_R[0, 2 + j] - J_L[0, 2 + j]
        Jfree[0, 1, j] = J_R[2, 2 + j] - J_L[2, 2 + j]
        Jfree[1, 0, j] = -Jfree[0, 0, j]
        Jfree[1, 1, j] = -Jfree[0, 1, j]
    return S, Jfree


project_stances = kernel(
    Tuple((C2, C3))(R2, R1, R1, R2, R2, R2, R2))(project_core)

ankle_terms = kernel(Tuple((C2, C2))(PLANAR_T, R1, R1))(ankle_terms_core)
planar_flight = kernel(
    Tuple((C2, C1, C1, C2, C2, C2, C2))(PLANAR_T, R1, R1))(planar_flight_core)


@core(inline=False)
def stance_set_core(model, q, v):
    """Both stance models and free-ankle Jacobians (:func:`project_core`
    of :func:`planar_flight_core`): S (2, 35), J (2, 2, 5)."""
    M, b, tau_g, J_L, J_R, a_L, a_R = planar_flight_core(model, q, v)
    return project_core(M, b, tau_g, J_L, J_R, a_L, a_R)


planar_stances = kernel(Tuple((C2, C3))(PLANAR_T, R1, R1))(stance_set_core)


@core
def blend_core(a, M1, b1, g1, M2, b2, g2):
    c = 1.0 - a
    n, m = M1.shape
    M = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            M[i, j] = a * M1[i, j] + c * M2[i, j]
    b = np.empty(b1.shape[0])
    g = np.empty(g1.shape[0])
    for i in range(b1.shape[0]):
        b[i] = a * b1[i] + c * b2[i]
    for i in range(g1.shape[0]):
        g[i] = a * g1[i] + c * g2[i]
    return M, b, g


blend_arrays = kernel(
    Tuple((C2, C1, C1))(F8, R2, R1, R1, R2, R1, R1))(blend_core)
