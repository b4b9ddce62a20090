"""Per-gait-cycle metrics of one trial log (Sections IV-C and V).

Every number is a mean absolute value over one phase (stance, swing, whole)
of one gait cycle of one leg, torques in Nm/kg (Table VI); legs pooled, a
row says which. :func:`cycle_rows`' columns (``tau_true``, ``tau_est``,
``est_error``, ``tracking_error``, ``power``, ``tau_wb``, ``floor`` = m_virt
|q̈| of eq. 21, ``felt`` = the moment of the person's wrenches about each exo
joint, ``force_x``/``force_z`` = the person's net force on the exo [N/kg],
...) are listed in docs/architecture.md, "Experiments and analysis".
:func:`window_rows` gives them per window of
:data:`~exo_drake.logs.segmentation.WINDOWS` (initial double stance, single
stance, terminal double stance, swing), :func:`human_effort_rows` the Table
VII stand-in, :func:`summarize` the ``metrics.json`` sub-dicts (the cycle
curves of the figures: :mod:`exo_drake.logs.cycle_curves`). NumPy only, so
a trial process does not load pandas; the analyses' pandas tables are
:mod:`exo_drake.logs.cycle_tables`.
"""

from __future__ import annotations

from typing import Mapping

import math

import numpy as np

from exo_drake.logs.butterworth import butter_lowpass, filtfilt
from exo_drake.logs.group_means import group_means
from exo_drake.logs.log_schema import (HUMAN_JOINTS, JOINT_COLUMNS, JOINTS,
                                           LEGS, MOTOR_COLUMNS, human_column)
from exo_drake.logs.segmentation import (WINDOWS, Cycle, Segmentation,
                                             SegmentationConfig, segment)
from exo_drake.config.params import ExoParams
from exo_drake.ports import GaitState

PHASES = ("stance", "swing", "whole")
QUANTITIES = ("tau_true", "tau_est", "est_error", "tracking_error",
              "tracking_error_est", "desired", "power", "motor", "tau_wb",
              "tracking_error_wb", "est_error_wb", "est_error_inertia", "floor",
              "felt", "force_x", "force_z")
# Columns of window_rows (per cycle and window, WINDOWS).
WINDOW_QUANTITIES = ("tau_true", "tau_est", "felt", "tau_wb", "force_x",
                     "force_z")
WINDOW_COLUMNS = ("leg", "cycle", "joint", "window", "n_samples",
                  *WINDOW_QUANTITIES)
# Signals of :func:`signal`; True -> divided by body mass when given.
SIGNALS = {
    "tau_true": True, "tau_est": True, "tau_desired": True,
    "tau_est_gamma0": True, "tracking_error": True, "est_error": True,
    "power": True, "q": False, "v": False, "motor": False,
    "human_torque": False, "human_q": False, "tau_wb": True,
    "tracking_error_wb": True, "est_error_wb": True,
    "est_error_inertia": True, "floor": True, "felt": True,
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
    b, c = butter_lowpass(4, cutoff_hz * 2.0 * dt)
    if len(t) <= 3 * max(len(b), len(c)):
        return a
    return filtfilt(b, c, a)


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
    elif name == "felt":
        x = (log["tau_int_joint_true"][:, c] if "tau_int_joint_true" in log
             else np.full(np.shape(log["t"]), np.nan))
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


def net_force(log: Mapping[str, np.ndarray],
              body_mass: float | None = None) -> np.ndarray:
    """(N, 2) [horizontal, vertical] net force of the person on the exo
    (``tau_int_fly_true[:, 0:2]``, eq. 9's base rows) [N], divided by
    ``body_mass`` when given; NaN without the key."""
    if "tau_int_fly_true" in log:
        f = np.asarray(log["tau_int_fly_true"], dtype=float)[:, 0:2]
    else:
        f = np.full((np.shape(log["t"])[0], 2), np.nan)
    return f / float(body_mass) if body_mass is not None else f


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


def _phase_mean(x: np.ndarray, c: Cycle, phase: str) -> float:
    """The signed mean (power) of ``x`` over ``phase`` of cycle ``c``."""
    s = x[c.phase(phase)]
    return float(np.mean(s)) if s.size else float("nan")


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
    force = np.abs(net_force(log, m))

    def quantities(leg: str, j: str):
        """(name, the signal's function) in the rows' column order."""
        return (
            ("tau_true", lambda: signal(log, "tau_true", leg, j, m)),
            ("tau_est", lambda: signal(log, "tau_est", leg, j, m)),
            ("est_error", lambda: signal(log, "est_error", leg, j, m)),
            ("tracking_error",
             lambda: signal(log, "tracking_error", leg, j, m)),
            ("tracking_error_est", lambda: (
                signal(log, "tau_est", leg, j, m)
                - signal(log, "tau_desired", leg, j, m))),
            ("desired", lambda: signal(log, "tau_desired", leg, j, m)),
            ("power", lambda: signal(log, "power", leg, j, m)),
            ("motor", lambda: signal(log, "motor", leg, j)),
            ("tau_wb", lambda: signal(log, "tau_wb", leg, j, m)),
            ("tracking_error_wb",
             lambda: signal(log, "tracking_error_wb", leg, j, m)),
            ("est_error_wb", lambda: signal(log, "est_error_wb", leg, j, m)),
            ("est_error_inertia",
             lambda: signal(log, "est_error_inertia", leg, j, m)),
            ("floor", lambda: signal(floor_log, "floor", leg, j, m)),
            ("felt", lambda: signal(log, "felt", leg, j, m)),
            ("force_x", lambda: force[:, 0]),
            ("force_z", lambda: force[:, 1]))

    rows = []
    for leg in LEGS:
        cycles = seg.cycles_of(leg)
        # One signal at a time, reduced to its phase means before the next
        # is made: the metrics are a trial's memory peak, and 28 signals of
        # a 65 s log held at once were 5 MB of it (docs/performance.md).
        means: dict[str, dict[str, list]] = {j: {} for j in JOINTS}
        for j in JOINTS:
            for q, make in quantities(leg, j):
                x = make()
                mean = _phase_mean if q == "power" else _phase_mean_abs
                means[j][q] = [[mean(x, c, ph) for ph in PHASES]
                               for c in cycles]
                del x
        for i, c in enumerate(cycles):
            for j in JOINTS:
                for k, ph in enumerate(PHASES):
                    row = {"leg": leg, "cycle": i, "t_start": float(t[c.start]),
                           "duration": float(t[c.end] - t[c.start]),
                           "stance_fraction": c.stance_fraction(),
                           "joint": j, "phase": ph}
                    for q, values in means[j].items():
                        row[q] = values[i][k]
                    rows.append(row)
    return rows


def _slice_mean_abs(x: np.ndarray, s: slice) -> float:
    v = x[s]
    return float(np.mean(np.abs(v))) if v.size else float("nan")


def window_rows(log: Mapping[str, np.ndarray], body_mass: float,
                seg: Segmentation | None = None, *,
                config: SegmentationConfig | None = None,
                discard_s: float | None = None) -> list[dict]:
    """One row per (leg, cycle, joint, window) of
    :data:`~exo_drake.logs.segmentation.WINDOWS` with the
    ``WINDOW_QUANTITIES`` columns: mean |true|, |estimate|, |felt|,
    |whole-body estimate| [Nm/kg] and the person's mean |net force| on the
    exo, horizontal and vertical [N/kg], over the window's samples (NaN for
    an empty window or a missing log key); rows of ``WINDOW_COLUMNS``."""
    m = _check_mass(body_mass)
    seg = _segment(log, seg, config, discard_s)
    force = np.abs(net_force(log, m))
    rows = []
    for leg in LEGS:
        sigs = {j: {"tau_true": signal(log, "tau_true", leg, j, m),
                    "tau_est": signal(log, "tau_est", leg, j, m),
                    "felt": signal(log, "felt", leg, j, m),
                    "tau_wb": signal(log, "tau_wb", leg, j, m),
                    "force_x": force[:, 0], "force_z": force[:, 1]}
                for j in JOINTS}
        for i, c in enumerate(seg.cycles_of(leg)):
            for w, sl in seg.windows(c).items():
                for j in JOINTS:
                    row = {"leg": leg, "cycle": i, "joint": j, "window": w,
                           "n_samples": len(range(*sl.indices(len(force))))}
                    for q, x in sigs[j].items():
                        row[q] = _slice_mean_abs(x, sl)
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
        "felt_nm_per_kg": {joint: {phase: mean |felt torque|}}
            (tau_int_joint_true; null without the key)
        "person_net_force_n_per_kg": {phase or window: {"horizontal": x,
            "vertical": x}}  mean |net force of the person on the exo|
            (tau_int_fly_true[:, 0:2]; null without the key)
        "windows_nm_per_kg": {joint: {window: {"true", "estimated", "felt",
            "paper_basis"}}}  per window of a cycle (segmentation.WINDOWS:
            initial_double_stance, single_stance, terminal_double_stance,
            swing)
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
    felt: dict = {}
    force: dict = {}
    windows: dict = {}
    if seg.cycles:
        means = group_means(
            cycle_rows(log, m, seg, params=params), ("joint", "phase"),
            ("tau_true", "tau_est", "est_error", "tracking_error",
             "tracking_error_est", "tau_wb", "est_error_wb",
             "est_error_inertia", "floor", "felt", "force_x", "force_z"))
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
        for j in JOINTS:
            felt[j] = {ph: _finite_or_none(means[(j, ph)]["felt"])
                       for ph in PHASES}
        force = {ph: {"horizontal": _finite_or_none(means[("hip", ph)]["force_x"]),
                      "vertical": _finite_or_none(means[("hip", ph)]["force_z"])}
                 for ph in PHASES}
        wm = group_means(window_rows(log, m, seg), ("joint", "window"),
                         WINDOW_QUANTITIES)
        for w in WINDOWS:
            for j in JOINTS:
                r = wm.get((j, w), dict.fromkeys(WINDOW_QUANTITIES, math.nan))
                windows.setdefault(j, {})[w] = {
                    "true": _finite_or_none(r["tau_true"]),
                    "estimated": _finite_or_none(r["tau_est"]),
                    "felt": _finite_or_none(r["felt"]),
                    "paper_basis": _finite_or_none(r["tau_wb"])}
            if w != "swing":
                r = wm.get(("hip", w), dict.fromkeys(WINDOW_QUANTITIES, math.nan))
                force[w] = {"horizontal": _finite_or_none(r["force_x"]),
                            "vertical": _finite_or_none(r["force_z"])}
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
        out["felt_nm_per_kg"] = felt
        out["person_net_force_n_per_kg"] = force
        out["windows_nm_per_kg"] = windows
    if extra:
        out["tracking_error_nm_per_kg"] = trk
        out["n_cycles"] = len(seg.cycles)
        out["averaging"] = averaging
    return out
