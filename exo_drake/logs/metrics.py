"""Per-gait-cycle metrics of one trial log (Sections IV-C and V).

Every number is a mean absolute value over one phase (stance, swing, whole)
of one gait cycle of one leg, torques in Nm/kg (Table VI); legs pooled, a
row says which. :func:`cycle_rows`' columns (``tau_true``, ``tau_est``,
``est_error``, ``tracking_error``, ``power``, ``tau_wb``, ``floor`` = m_virt
|q̈| of eq. 21, ...) are listed in docs/architecture.md, "Experiments and
analysis". :func:`human_effort_rows` (Table VII stand-in),
:func:`cycle_curves` (0..100 % of each cycle, 1 % bins), :func:`summarize`
(the ``metrics.json`` sub-dicts). NumPy only, so a trial process does not
load pandas; the analyses' pandas tables are
:mod:`exo_drake.logs.cycle_tables`.
"""

from __future__ import annotations

from typing import Iterable, Mapping, Sequence

import math

import numpy as np
from scipy.signal import butter, filtfilt

from exo_drake.logs.log_schema import (HUMAN_JOINTS, JOINT_COLUMNS, JOINTS,
                                           LEGS, MOTOR_COLUMNS, human_column)
from exo_drake.logs.segmentation import (Cycle, Segmentation,
                                             SegmentationConfig, segment)
from exo_drake.config.params import ExoParams
from exo_drake.ports import GaitState

PHASES = ("stance", "swing", "whole")
QUANTITIES = ("tau_true", "tau_est", "est_error", "tracking_error",
              "tracking_error_est", "desired", "power", "motor", "tau_wb",
              "tracking_error_wb", "est_error_wb", "est_error_inertia", "floor")
# Signals of :func:`signal`; True -> divided by body mass when given.
SIGNALS = {
    "tau_true": True, "tau_est": True, "tau_desired": True,
    "tau_est_gamma0": True, "tracking_error": True, "est_error": True,
    "power": True, "q": False, "v": False, "motor": False,
    "human_torque": False, "human_q": False, "tau_wb": True,
    "tracking_error_wb": True, "est_error_wb": True,
    "est_error_inertia": True, "floor": True,
}
# Low-pass of the measured accelerations of the floor metric: 10 Hz, zero
# phase (Section II-C filters its numerically differentiated accelerations
# at 10 Hz), 4th-order Butterworth.
ACCELERATION_CUTOFF_HZ = 10.0
DEFAULT_DISCARD_S = 5.0  # Section IV-A: "the first five seconds ... discarded"


def joint_accelerations(t: np.ndarray, v: np.ndarray, *,
                        cutoff_hz: float = ACCELERATION_CUTOFF_HZ) -> np.ndarray:
    """q̈ (N, k) of the logged rates ``v`` (N, k): central differences,
    then the zero-phase low-pass (offline: the whole log is known)."""
    t = np.asarray(t, dtype=float)
    v = np.asarray(v, dtype=float)
    a = np.gradient(v, t, axis=0)
    dt = float(np.median(np.diff(t)))
    b, c = butter(4, cutoff_hz * 2.0 * dt)
    if len(t) <= 3 * max(len(b), len(c)):
        return a
    return filtfilt(b, c, a, axis=0)


def virtual_masses(gait_state: np.ndarray, params: ExoParams | None = None
                   ) -> np.ndarray:
    """(N, 5) Table IV virtual masses [backpack, thigh, shank, thigh, shank]
    by gait state: single stance in left/right stance, double stance
    otherwise (the QP's rule, eq. 21)."""
    p = params if params is not None else ExoParams()
    s, d = p.virtual_mass_single, p.virtual_mass_double
    single = np.array([s.backpack, s.thigh, s.shank, s.thigh, s.shank])
    double = np.array([d.backpack, d.thigh, d.shank, d.thigh, d.shank])
    gs = np.round(np.asarray(gait_state, dtype=float))
    ss = (gs == GaitState.LEFT_STANCE) | (gs == GaitState.RIGHT_STANCE)
    return np.where(ss[:, None], single, double)


def add_control_law_floor(log: dict, params: ExoParams | None = None) -> dict:
    """Set ``log["control_law_floor"]`` (N, 5) = m_virt |q̈| [Nm] (in place;
    the floor of eq. 21) and return ``log``."""
    acc = joint_accelerations(log["t"], log["v"])
    log["control_law_floor"] = virtual_masses(log["gait_state"], params) * np.abs(acc)
    return log


def signal(log: Mapping[str, np.ndarray], name: str, leg: str, joint: str,
           body_mass: float | None = None) -> np.ndarray:
    """One time series of ``log`` for ``leg``/``joint`` (see ``SIGNALS``).

    Signed values: ``tracking_error`` = true − desired, ``est_error`` =
    estimate − true, ``power`` = τ_int,true · q̇ [W]. Torques and power are
    divided by ``body_mass`` when it is given.
    """
    if name not in SIGNALS:
        raise ValueError(f"signal: unknown name {name!r}; one of {sorted(SIGNALS)}")
    if name.startswith("human"):
        key = "human_joint_torque" if name == "human_torque" else "human_q"
        k = np.shape(log[key])[1]
        if joint not in HUMAN_JOINTS[k]:
            raise ValueError(f"signal: {key} has no {joint!r} column")
        return np.asarray(log[key][:, human_column(leg, joint, k)], dtype=float)
    if joint not in JOINTS:
        raise ValueError(f"signal: joint must be hip|knee, got {joint!r}")
    c = JOINT_COLUMNS[leg][joint]
    if name == "tau_true":
        x = log["tau_int_true"][:, c]
    elif name == "tau_est":
        x = log["tau_int_estimate"][:, c]
    elif name == "tau_desired":
        x = log["tau_int_desired"][:, c]
    elif name == "tau_est_gamma0":
        x = log["tau_int_estimate_gamma0"][:, c]
    elif name in ("tau_wb", "tracking_error_wb"):
        if "tau_int_estimate_wb" in log:
            x = log["tau_int_estimate_wb"][:, c]
        else:
            x = np.full(np.shape(log["t"]), np.nan)
        if name == "tracking_error_wb":
            x = x - log["tau_int_desired"][:, c]
    elif name in ("est_error_wb", "est_error_inertia"):
        key = ("tau_int_estimate_wb" if name == "est_error_wb"
               else "tau_int_estimate_wb_inertia")
        if key in log:
            x = log[key][:, c] - log["tau_int_true"][:, c]
        else:
            x = np.full(np.shape(log["t"]), np.nan)
    elif name == "floor":
        if "control_law_floor" not in log:
            log = add_control_law_floor(dict(log))
        x = log["control_law_floor"][:, c]
    elif name == "tracking_error":
        x = log["tau_int_true"][:, c] - log["tau_int_desired"][:, c]
    elif name == "est_error":
        x = log["tau_int_estimate"][:, c] - log["tau_int_true"][:, c]
    elif name == "power":
        x = log["tau_int_true"][:, c] * log["v"][:, c]
    elif name == "q":
        x = log["q"][:, c]
    elif name == "v":
        x = log["v"][:, c]
    else:  # motor
        x = log["motor_torque"][:, MOTOR_COLUMNS[leg][joint]]
    x = np.asarray(x, dtype=float)
    if body_mass is not None and SIGNALS[name]:
        x = x / float(body_mass)
    return x


def _check_mass(body_mass: float) -> float:
    m = float(body_mass)
    if not (np.isfinite(m) and m > 0):
        raise ValueError(f"body_mass: must be a finite mass > 0 kg, got {body_mass}")
    return m


def auto_discard(t: np.ndarray) -> float:
    """5 s (Section IV-A) when the run is at least 10 s long, else 0 s, so
    short runs keep their cycles ("when the run is long enough")."""
    return DEFAULT_DISCARD_S if (t[-1] - t[0]) >= 2 * DEFAULT_DISCARD_S else 0.0


def _segment(log, seg, config, discard_s):
    if seg is not None:
        return seg
    t = np.asarray(log["t"], dtype=float)
    d = auto_discard(t) if discard_s is None else float(discard_s)
    return segment(log, config, discard_s=d)


def _phase_mean_abs(x: np.ndarray, c: Cycle, phase: str) -> float:
    s = x[c.phase(phase)]
    return float(np.mean(np.abs(s))) if s.size else float("nan")


CYCLE_COLUMNS = ("leg", "cycle", "t_start", "duration", "stance_fraction",
                 "joint", "phase", *QUANTITIES)
EFFORT_COLUMNS = ("leg", "cycle", "joint", "phase", "effort")


def cycle_rows(log: Mapping[str, np.ndarray], body_mass: float,
               seg: Segmentation | None = None, *,
               config: SegmentationConfig | None = None,
               discard_s: float | None = None,
               params: ExoParams | None = None) -> list[dict]:
    """One row (a dict of ``CYCLE_COLUMNS``) per (leg, cycle, joint, phase)
    with the ``QUANTITIES`` columns.

    ``seg`` defaults to :func:`segment` with ``discard_s`` (``None`` ->
    :func:`auto_discard`); ``params``: the Table IV masses of the floor
    (default: models/x2_params.yaml's). Extra columns: ``leg``, ``cycle``
    (index within the leg), ``t_start`` [s], ``duration`` [s],
    ``stance_fraction``, ``joint``, ``phase``.
    """
    m = _check_mass(body_mass)
    seg = _segment(log, seg, config, discard_s)
    t = np.asarray(log["t"], dtype=float)
    floor_log = (log if "control_law_floor" in log
                 else add_control_law_floor(dict(log), params))
    rows = []
    for leg in LEGS:
        sigs = {j: {
            "tau_true": signal(log, "tau_true", leg, j, m),
            "tau_est": signal(log, "tau_est", leg, j, m),
            "est_error": signal(log, "est_error", leg, j, m),
            "tracking_error": signal(log, "tracking_error", leg, j, m),
            "tracking_error_est": (signal(log, "tau_est", leg, j, m)
                                   - signal(log, "tau_desired", leg, j, m)),
            "desired": signal(log, "tau_desired", leg, j, m),
            "power": signal(log, "power", leg, j, m),
            "motor": signal(log, "motor", leg, j),
            "tau_wb": signal(log, "tau_wb", leg, j, m),
            "tracking_error_wb": signal(log, "tracking_error_wb", leg, j, m),
            "est_error_wb": signal(log, "est_error_wb", leg, j, m),
            "est_error_inertia": signal(log, "est_error_inertia", leg, j, m),
            "floor": signal(floor_log, "floor", leg, j, m),
        } for j in JOINTS}
        for i, c in enumerate(seg.cycles_of(leg)):
            for j in JOINTS:
                for ph in PHASES:
                    row = {"leg": leg, "cycle": i, "t_start": float(t[c.start]),
                           "duration": float(t[c.end] - t[c.start]),
                           "stance_fraction": c.stance_fraction(),
                           "joint": j, "phase": ph}
                    for q, x in sigs[j].items():
                        if q == "power":  # signed mean, not |.|
                            s = x[c.phase(ph)]
                            row[q] = float(np.mean(s)) if s.size else float("nan")
                        else:
                            row[q] = _phase_mean_abs(x, c, ph)
                    rows.append(row)
    return rows


def human_effort_rows(log: Mapping[str, np.ndarray],
                      seg: Segmentation | None = None, *,
                      config: SegmentationConfig | None = None,
                      discard_s: float | None = None) -> list[dict]:
    """Mean |person joint torque| [Nm] per (leg, cycle, joint, phase);
    joints hip, knee (and ankle when the log has 6 columns): rows of
    ``EFFORT_COLUMNS`` (column ``effort``)."""
    seg = _segment(log, seg, config, discard_s)
    k = np.shape(log["human_joint_torque"])[1]
    rows = []
    for leg in LEGS:
        for i, c in enumerate(seg.cycles_of(leg)):
            for j in HUMAN_JOINTS[k]:
                x = signal(log, "human_torque", leg, j)
                for ph in PHASES:
                    rows.append({"leg": leg, "cycle": i, "joint": j,
                                 "phase": ph, "effort": _phase_mean_abs(x, c, ph)})
    return rows


def group_means(rows: Iterable[Mapping], by: Sequence[str],
                columns: Sequence[str]) -> dict[tuple, dict[str, float]]:
    """Mean of each of ``columns`` over the rows of each group of equal
    ``by`` values, NaN skipped (NaN where a group has no other value): the
    numbers of pandas' ``DataFrame.groupby(by)[columns].mean()``,
    bit for bit, so ``metrics.json`` is the same with or without a
    DataFrame. pandas sums each group in row order with Kahan's
    compensated summation (the compensation reset to 0 where it is NaN,
    i.e. after an infinite value) and divides by the count;
    ``tests/test_analysis_metrics.py`` checks the equality on random
    values with NaN and infinities."""
    acc: dict[tuple, list] = {}
    for row in rows:
        key = tuple(row[b] for b in by)
        state = acc.setdefault(key, [[0.0, 0.0, 0] for _ in columns])
        for st, col in zip(state, columns):
            val = float(row[col])
            if val != val:                  # NaN: skipped
                continue
            y = val - st[1]
            t = st[0] + y
            comp = t - st[0] - y
            st[1] = 0.0 if comp != comp else comp
            st[0] = t
            st[2] += 1
    return {key: {col: (st[0] / st[2] if st[2] else math.nan)
                  for st, col in zip(state, columns)}
            for key, state in acc.items()}


def normalized_cycle(x: np.ndarray, c: Cycle, n_points: int = 101) -> np.ndarray:
    """``x`` over cycle ``c`` resampled to ``n_points`` at 0..100 % of the
    cycle (linear interpolation in sample index, end sample = next heel
    strike)."""
    seg = np.asarray(x, dtype=float)[c.start:c.end + 1]
    if c.end >= np.shape(x)[0]:
        seg = np.asarray(x, dtype=float)[c.start:c.end]
    src = np.linspace(0.0, 1.0, seg.shape[0])
    return np.interp(np.linspace(0.0, 1.0, n_points), src, seg)


def binned_cycle(x: np.ndarray, c: Cycle, n_points: int = 101) -> np.ndarray:
    """``x`` over cycle ``c`` at 0..100 % of the cycle, each point the mean
    of ``x`` (linear between samples) over its bin of 100/(n_points - 1) %
    of the cycle, centred on the point: the curve a 1 % grid can show.

    :func:`normalized_cycle` samples the signal at the grid points; a cycle
    of ~500 samples then shows every fifth sample, so a transient of a
    few samples appears as an isolated spike -- always at 0 and 100 %
    when it follows the heel strike that both ends of the window are
    (WECC's estimate answers the heel-strike impact for ~3 ticks). The
    bins of 0 % and 100 % are centred on the two heel strikes and reach
    into the neighbouring cycles (clipped at the ends of the log), so the
    two ends are averaged the same way as every other point."""
    x = np.asarray(x, dtype=float)
    n = x.shape[0]
    # the integral of the piecewise-linear signal from sample 0 to u
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (x[1:] + x[:-1]))])

    def integral(u: np.ndarray) -> np.ndarray:
        i = np.minimum(np.floor(u).astype(int), n - 2)
        f = u - i
        return cum[i] + x[i] * f + 0.5 * (x[i + 1] - x[i]) * f * f

    centre = c.start + (c.end - c.start) * np.linspace(0.0, 1.0, n_points)
    half = 0.5 * (c.end - c.start) / (n_points - 1)
    lo = np.clip(centre - half, 0.0, n - 1.0)
    hi = np.clip(centre + half, 0.0, n - 1.0)
    width = hi - lo
    mean = (integral(hi) - integral(lo)) / np.where(width > 0, width, 1.0)
    return np.where(width > 0, mean,
                    np.interp(centre, np.arange(n, dtype=float), x))


def cycle_curves(log: Mapping[str, np.ndarray], seg: Segmentation, name: str,
                 joint: str, body_mass: float | None = None, *,
                 legs: tuple[str, ...] = LEGS,
                 n_points: int = 101) -> tuple[np.ndarray, np.ndarray]:
    """Time-normalised curves of signal ``name`` over every valid cycle of
    ``legs`` (pooled, :func:`binned_cycle`): returns (curves (n_cycles,
    n_points), stance fractions (n_cycles,))."""
    curves, fr = [], []
    for leg in legs:
        x = signal(log, name, leg, joint, body_mass)
        for c in seg.cycles_of(leg):
            curves.append(binned_cycle(x, c, n_points))
            fr.append(c.stance_fraction())
    if not curves:
        return np.zeros((0, n_points)), np.zeros(0)
    return np.vstack(curves), np.asarray(fr)


def _div(a: float, b: float) -> float:
    """a / b as NumPy divides two float64 scalars (inf or NaN for b = 0,
    where Python's float division raises)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return float(np.float64(a) / np.float64(b))


def _finite_or_none(x) -> float | None:
    x = float(x)
    return x if np.isfinite(x) else None


def _fallback_means(log, seg: Segmentation, m: float, t_keep: float):
    """Sample means over contact masks when a run has no complete cycle."""
    t = np.asarray(log["t"], dtype=float)
    keep = t >= t_keep
    out = {}
    for j in JOINTS:
        for ph in PHASES:
            acc: dict[str, list] = {"tau_true": [], "tau_est": [],
                                    "est_error": [], "tracking_error": []}
            for leg in LEGS:
                contact = seg.events[leg].contact
                mask = keep & {"stance": contact, "swing": ~contact,
                               "whole": np.ones_like(contact)}[ph]
                for q in acc:
                    x = signal(log, q, leg, j, m)[mask]
                    if x.size:
                        acc[q].append(np.abs(x))
            out[(j, ph)] = {q: (float(np.mean(np.concatenate(v))) if v else None)
                            for q, v in acc.items()}
    return out


def summarize(log: Mapping[str, np.ndarray], body_mass: float, *,
              config: SegmentationConfig | None = None,
              discard_s: float | None = None, extra: bool = False,
              params: ExoParams | None = None) -> dict:
    """The ``metrics.json`` sub-dicts of one run (issue 4 schema)::

        {"interaction_torque_nm_per_kg":
            {"hip"|"knee": {"stance"|"swing"|"whole": {"true": x, "estimated": x}}},
         "estimator_error_nm_per_kg": {"hip"|"knee": {"stance"|"swing"|"whole": x}}}

    Means over all valid cycles of both legs of the per-cycle mean absolute
    values (Nm/kg). ``discard_s=None`` -> :func:`auto_discard`. A run with no
    complete cycle falls back to sample means over the contact masks after
    the discard window (``None`` where a phase has no samples).
    ``extra=True`` adds ``"tracking_error_nm_per_kg"`` (same shape as the
    estimator error), ``"n_cycles"`` and ``"averaging"``
    (``"cycles"`` | ``"samples"``).

    With complete cycles also::

        "paper_basis_nm_per_kg": {joint: {phase: mean |whole-body estimate|}}
            (the paper's basis of Table VI; null without tau_int_estimate_wb)
        "control_law_floor_nm_per_kg": {joint: {phase: mean m_virt |q̈|}}
        "floor_ratio": {joint: {phase: {"true": mean |τ_int − τ_int*| / floor,
                                        "estimated": mean |estimate − τ_int*| / floor}}}
        "estimator_error_inertia_nm_per_kg": {joint: {phase: {
            "none": mean |whole-body estimate − true|,
            "measured": the same with M_i q̈ measured}}} (null without the keys)
    """
    m = _check_mass(body_mass)
    t = np.asarray(log["t"], dtype=float)
    d = auto_discard(t) if discard_s is None else float(discard_s)
    seg = segment(log, config, discard_s=d)
    itq: dict = {}
    err: dict = {}
    trk: dict = {}
    basis: dict = {}
    floor: dict = {}
    ratio: dict = {}
    inertia: dict = {}
    if seg.cycles:
        means = group_means(
            cycle_rows(log, m, seg, params=params), ("joint", "phase"),
            ("tau_true", "tau_est", "est_error", "tracking_error",
             "tracking_error_est", "tau_wb", "est_error_wb",
             "est_error_inertia", "floor"))
        for j in JOINTS:
            itq[j], err[j], trk[j] = {}, {}, {}
            basis[j], floor[j], ratio[j], inertia[j] = {}, {}, {}, {}
            for ph in PHASES:
                r = means[(j, ph)]
                itq[j][ph] = {"true": r["tau_true"],
                              "estimated": r["tau_est"]}
                err[j][ph] = r["est_error"]
                trk[j][ph] = r["tracking_error"]
                basis[j][ph] = _finite_or_none(r["tau_wb"])
                floor[j][ph] = r["floor"]
                inertia[j][ph] = {
                    "none": _finite_or_none(r["est_error_wb"]),
                    "measured": _finite_or_none(r["est_error_inertia"])}
                ratio[j][ph] = {
                    "true": _finite_or_none(_div(r["tracking_error"],
                                                 r["floor"])),
                    "estimated": _finite_or_none(_div(r["tracking_error_est"],
                                                      r["floor"]))}
        averaging = "cycles"
    else:
        fb = _fallback_means(log, seg, m, t[0] + d)
        for j in JOINTS:
            itq[j], err[j], trk[j] = {}, {}, {}
            for ph in PHASES:
                r = fb[(j, ph)]
                itq[j][ph] = {"true": r["tau_true"], "estimated": r["tau_est"]}
                err[j][ph] = r["est_error"]
                trk[j][ph] = r["tracking_error"]
        averaging = "samples"
    out: dict = {"interaction_torque_nm_per_kg": itq,
           "estimator_error_nm_per_kg": err}
    if seg.cycles:
        out["paper_basis_nm_per_kg"] = basis
        out["control_law_floor_nm_per_kg"] = floor
        out["floor_ratio"] = ratio
        out["estimator_error_inertia_nm_per_kg"] = inertia
    if extra:
        out["tracking_error_nm_per_kg"] = trk
        out["n_cycles"] = len(seg.cycles)
        out["averaging"] = averaging
    return out
