"""Friction identification, Section II-C (eqs. 11-14, Table III).

The exo hangs by its backpack; chirp torques (eq. 12)
``τ_motor = A sin(6π t² / T)`` drive the hip and knee of one leg. Per joint j,
with friction *resisting* motion and the rotor inertia I_r on the diagonal,

    y_j = τ_motor,j − [(M_fly + I_r) q̈ + b_fly + g_fly]_j = c0_j sign(θ̇_j) + c1_j θ̇_j

is fitted by ordinary least squares (R² of y_j). q̈: nine-point central
difference; 10 Hz zero-phase Butterworth on the whole equation
(``filtering="equation"``) or on q̈ only (the paper's); samples with
|θ̇_j| > ``v_min`` away from the joint limits. Checks raise
:class:`~exo_drake.experiments.friction.checks.FrictionCheckError` (or warn
with ``force=True``). The derivation: docs/architecture.md, "Experiments
and analysis".
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from exo_drake.dynamics.whole_body import WholeBodyDynamics
from exo_drake.logs.butterworth import butter_lowpass, filtfilt
from exo_drake.experiments.friction.checks import (FrictionCheckError,
                                                   chirp_problems,
                                                   check_sampling,
                                                   fit_problems)
from exo_drake.experiments.friction.data import (FrictionData, FrictionResult,
                                                 JointFit)
from exo_drake.config.params import JOINT_NAMES, ExoParams

NINE_POINT = np.array([1 / 280, -4 / 105, 1 / 5, -4 / 5, 0.0,
                       4 / 5, -1 / 5, 4 / 105, -1 / 280])


def nine_point_derivative(x: np.ndarray, dt: float) -> np.ndarray:
    """Nine-point central difference along axis 0 (module doc); the four
    samples at each end, where the stencil does not fit, are NaN."""
    x = np.asarray(x, dtype=float)
    out = np.full_like(x, np.nan)
    n = x.shape[0]
    if n < 9:
        return out
    acc = np.zeros_like(x[4:n - 4])
    for k, c in enumerate(NINE_POINT):
        if c != 0.0:
            acc = acc + c * x[k:n - 8 + k]
    out[4:n - 4] = acc / dt
    return out


def lowpass_zero_phase(x: np.ndarray, dt: float, cutoff_hz: float = 10.0,
                       order: int = 4) -> np.ndarray:
    """Butterworth low-pass run forwards and backwards (zero phase) along
    axis 0; NaN samples at the ends (from the difference) are kept NaN."""
    x = np.asarray(x, dtype=float)
    nyq = 0.5 / dt
    if not 0 < cutoff_hz < nyq:
        raise ValueError(f"cutoff_hz: must be in (0, {nyq:g}) Hz, got {cutoff_hz}")
    b, a = butter_lowpass(order, cutoff_hz / nyq)
    ok = np.all(np.isfinite(x.reshape(x.shape[0], -1)), axis=1)
    out = np.full_like(x, np.nan)
    idx = np.flatnonzero(ok)
    if idx.size == 0:
        return out
    lo, hi = idx[0], idx[-1] + 1
    if not ok[lo:hi].all():
        raise ValueError("lowpass_zero_phase: NaN inside the signal")
    padlen = min(3 * max(len(a), len(b)), hi - lo - 1)
    out[lo:hi] = filtfilt(b, a, x[lo:hi], padlen=padlen)
    return out


def _dilate(mask: np.ndarray, k: int) -> np.ndarray:
    if k <= 0 or not mask.any():
        return mask
    c = np.convolve(mask.astype(float), np.ones(2 * k + 1), mode="same")
    return c > 0.5


def _excited_joints(data: FrictionData) -> list[int]:
    amp = np.max(np.abs(data.tau_motor), axis=0)
    return [j for j in range(4) if amp[j] > 0.5]


def identify_friction(data: FrictionData, params: ExoParams, *,
                      joints: Sequence[str] | None = None,
                      cutoff_hz: float = 10.0, filtering: str = "equation",
                      v_min: float = 0.05, limit_margin_deg: float = 3.0,
                      guard_s: float = 0.15,
                      include_rotor: bool = True,
                      force: bool = False) -> FrictionResult:
    """Least squares on eq. 14 (signs as derived in the module doc) for
    c0 [Nm], c1 [Nm s] and R² of each joint in ``joints`` (names of
    ``JOINT_NAMES``; default: every joint with a commanded torque).

    ``filtering="acceleration"`` is the paper's recipe: only q̈ is
    low-passed. ``"equation"`` (default) applies the same zero-phase
    low-pass to the whole of eq. 14 -- the residual ``τ_motor − (M q̈ + b +
    g)`` and both regressors sign(θ̇), θ̇ -- which keeps the regression
    consistent (the filter is linear, so the filtered equation holds with
    the same c0, c1). With acceleration-only filtering the Coulomb
    switching at each velocity reversal (a square wave whose harmonics
    pass 10 Hz once the chirp passes ~3 Hz) is removed from q̈ but not from
    sign(θ̇); that biases c1 (simulated rig, left knee, true 3.25 Nm s:
    two 15 s chirps 3.94 (+21 %), the full 4 x 60 s protocol 3.56 (+10 %);
    equation filtering 3.34 and 3.32 (+3 %, +2 %)).

    The checks of the module doc raise :class:`FrictionCheckError` naming
    every problem found; ``force=True`` fits anyway (a bad sampling still
    raises) and lists them in ``FrictionResult.warnings``.
    """
    if filtering not in ("equation", "acceleration"):
        raise ValueError("filtering: must be 'equation' or 'acceleration', "
                         f"got {filtering!r}")
    if joints is None:
        jidx = _excited_joints(data)
    else:
        jidx = []
        for name in joints:
            if name not in JOINT_NAMES:
                raise ValueError(f"joints: unknown joint {name!r}; one of {JOINT_NAMES}")
            jidx.append(JOINT_NAMES.index(name))
    if not jidx:
        raise ValueError("identify_friction: no joint has a commanded torque")
    check_sampling(data)
    src = f"{data.source}: " if data.source else ""
    problems = chirp_problems(data, jidx)
    if problems and not force:
        raise FrictionCheckError(
            f"{src}not a hung-exo chirp recording: " + "; ".join(problems)
            + " (force=True / --force fits anyway)")
    dt = float(np.median(np.diff(data.t)))
    n = data.t.shape[0]
    v = np.full((n, 4), np.nan)
    qdd = np.full((n, 4), np.nan)
    th0d = np.zeros(n)
    th0dd = np.zeros(n)
    edge = np.zeros(n, dtype=bool)
    segments = [np.flatnonzero(data.segment == s) for s in np.unique(data.segment)]
    for sel in segments:
        if data.v is None:
            vs = lowpass_zero_phase(nine_point_derivative(data.q[sel], dt), dt,
                                    cutoff_hz)
        else:
            vs = data.v[sel]
        v[sel] = vs
        qdd[sel] = nine_point_derivative(vs, dt)
        if np.ptp(data.theta0[sel]) > 1e-6:
            w = lowpass_zero_phase(nine_point_derivative(data.theta0[sel], dt),
                                   dt, cutoff_hz)
            th0d[sel] = np.nan_to_num(w)
            th0dd[sel] = np.nan_to_num(lowpass_zero_phase(
                nine_point_derivative(np.nan_to_num(w), dt), dt, cutoff_hz))
        if filtering == "acceleration":
            qdd[sel] = lowpass_zero_phase(qdd[sel], dt, cutoff_hz)
        k = min(sel.size, 4 * (2 if data.v is None else 1) + 12)
        edge[sel[:k]] = True
        edge[sel[-k:]] = True
    finite = np.all(np.isfinite(v), axis=1) & np.all(np.isfinite(qdd), axis=1)
    # Joint-limit proximity of the moving joints, with a guard band.
    lim = params.limits
    lo = np.radians([lim.hip_min_deg, lim.knee_min_deg] * 2)
    hi = np.radians([lim.hip_max_deg, lim.knee_max_deg] * 2)
    margin = math.radians(limit_margin_deg)
    near = np.zeros(n, dtype=bool)
    for j in jidx:
        near |= (data.q[:, j] < lo[j] + margin) | (data.q[:, j] > hi[j] - margin)
    near = _dilate(near, int(round(guard_s / dt)))
    wbd = WholeBodyDynamics(params)
    ia = params.drive.apparent_inertia if include_rotor else 0.0
    # Residual of eq. 14 without friction: y = τ_motor − (M q̈ + b + g).
    y = np.full((n, 4), np.nan)
    for i in np.flatnonzero(finite):
        qf = np.r_[0.0, 0.0, data.theta0[i], data.q[i]]
        vf = np.r_[0.0, 0.0, th0d[i], v[i]]
        af = np.r_[0.0, 0.0, th0dd[i], qdd[i]]
        dyn = wbd.flight(qf, vf)
        lhs = dyn.M[3:, :] @ af + dyn.b[3:] + dyn.g[3:] + ia * qdd[i]
        y[i] = data.tau_motor[i] - lhs
    reg_sign = np.sign(np.nan_to_num(v))
    reg_v = np.nan_to_num(v)
    if filtering == "equation":
        for sel in segments:
            ok = finite[sel]
            if ok.sum() < 20:
                continue
            idx = sel[ok]  # finite samples are contiguous within a segment
            y[idx] = lowpass_zero_phase(y[idx], dt, cutoff_hz)
            reg_sign[idx] = lowpass_zero_phase(reg_sign[idx], dt, cutoff_hz)
            reg_v[idx] = lowpass_zero_phase(reg_v[idx], dt, cutoff_hz)
    use = finite & ~edge & ~near & np.all(np.isfinite(y), axis=1)
    fits = {}
    for j in jidx:
        rows = np.flatnonzero(use & (np.abs(np.nan_to_num(v[:, j])) > v_min))
        name = JOINT_NAMES[j]
        if rows.size < 10:
            fits[name] = JointFit(name, float("nan"), float("nan"), float("nan"),
                                  int(rows.size))
            continue
        A = np.column_stack([reg_sign[rows, j], reg_v[rows, j]])
        yy = y[rows, j]
        coef, *_ = np.linalg.lstsq(A, yy, rcond=None)
        res = yy - A @ coef
        ss_tot = float(np.sum((yy - yy.mean()) ** 2))
        r2 = 1.0 - float(res @ res) / ss_tot if ss_tot > 0 else float("nan")
        fits[name] = JointFit(name, float(coef[0]), float(coef[1]), r2,
                              int(rows.size))
    result = FrictionResult(fits, include_rotor, cutoff_hz, filtering,
                            notes=list(data.notes))
    bad_fit = fit_problems(result)
    if bad_fit and not force:
        raise FrictionCheckError(f"{src}implausible friction fit: "
                                 + "; ".join(bad_fit)
                                 + " (force=True / --force reports it anyway)")
    result.warnings = problems + bad_fit
    return result
