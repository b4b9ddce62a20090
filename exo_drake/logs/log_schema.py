"""The trial log: one dict of numpy arrays sampled at the control rate.

``N`` ticks at 333 Hz (Section II-A); joint order left hip, left knee, right
hip, right knee; 5-vectors prepend the backpack (θ0). Required: ``t``,
``q``, ``v`` (N, 5), ``grf_left``, ``grf_right`` (N, 2: Fx forward, Fz up
[N]), ``tau_int_true``, ``tau_int_estimate``, ``tau_int_desired`` (N, 5 [Nm],
user on exo), ``motor_torque`` (N, 4), ``human_joint_torque`` (N, 4 or 6),
``gait_state``, ``alpha``, ``fault`` (N,); optional among others
``tau_int_joint_true`` (N, 5: the felt torque, the moment of the person's
wrenches about each exo joint [Nm]) and ``tau_int_fly_true`` (N, 7: the
person's generalized force in flight coordinates, eq. 9, [0:2] its net
force on the exo [N]); every optional key and unit: docs/architecture.md,
"Experiments and analysis". A component a controller does not estimate is
0; NaN only for "not available" in optional keys.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

# Column indices of the 5-vectors [θ0, LH, LK, RH, RK].
BACKPACK = 0
JOINT_COLUMNS = {"left": {"hip": 1, "knee": 2}, "right": {"hip": 3, "knee": 4}}
# Column indices of the 4-vectors [LH, LK, RH, RK] (motor torque).
MOTOR_COLUMNS = {"left": {"hip": 0, "knee": 1}, "right": {"hip": 2, "knee": 3}}
LEGS = ("left", "right")
JOINTS = ("hip", "knee")
HUMAN_JOINTS = {4: ("hip", "knee"), 6: ("hip", "knee", "ankle")}

# key -> number of columns (None: 1-D of length N).
REQUIRED_KEYS: dict[str, int | None] = {
    "t": None,
    "q": 5,
    "v": 5,
    "grf_left": 2,
    "grf_right": 2,
    "tau_int_true": 5,
    "tau_int_estimate": 5,
    "tau_int_desired": 5,
    "motor_torque": 4,
    "human_joint_torque": -1,  # k in HUMAN_JOINTS
    "gait_state": None,
    "alpha": None,
    "fault": None,
}
OPTIONAL_KEYS: dict[str, int | None] = {
    "gamma": None,
    "joint_torque_measured": 4,
    "tau_int_estimate_gamma0": 5,
    "tau_int_estimate_wb": 5,
    "tau_int_estimate_wb_inertia": 5,
    "human_q": -1,
    "tau_int_joint_true": 5,
    "tau_int_fly_true": 7,
}
# Optional keys that may hold NaN ("not available").
_NAN_ALLOWED = {"gamma", "tau_int_estimate_gamma0", "tau_int_estimate_wb",
                "tau_int_estimate_wb_inertia", "human_q",
                "joint_torque_measured"}


class LogError(ValueError):
    """A log is missing a key or has a wrong shape / non-finite values."""


def human_column(leg: str, joint: str, k: int) -> int:
    """Column of ``human_joint_torque`` for ``leg``/``joint`` when it has k
    columns (first half left leg, second half right leg)."""
    names = HUMAN_JOINTS[k]
    return (0 if leg == "left" else len(names)) + names.index(joint)


def _check_array(key: str, a: np.ndarray, cols: int | None, n: int,
                 allow_nan: bool) -> np.ndarray:
    a = np.asarray(a)
    if a.dtype.kind not in "fiub":
        raise LogError(f"log[{key!r}]: must be numeric, got dtype {a.dtype}")
    a = a.astype(float)
    if cols is None:
        if a.ndim == 2 and a.shape[1] == 1:
            a = a[:, 0]
        if a.shape != (n,):
            raise LogError(f"log[{key!r}]: expected shape ({n},), got {a.shape}")
    else:
        if a.ndim != 2 or a.shape[0] != n:
            raise LogError(f"log[{key!r}]: expected shape ({n}, "
                           f"{cols if cols > 0 else 'k'}), got {a.shape}")
        if cols > 0 and a.shape[1] != cols:
            raise LogError(f"log[{key!r}]: expected {cols} columns, got "
                           f"{a.shape[1]}")
        if cols < 0 and a.shape[1] not in HUMAN_JOINTS:
            raise LogError(f"log[{key!r}]: expected 4 or 6 columns "
                           f"(see HUMAN_JOINTS), got {a.shape[1]}")
    bad = ~np.isfinite(a) if not allow_nan else np.isinf(a)
    if bad.any():
        first = int(np.argwhere(bad)[0][0])
        raise LogError(f"log[{key!r}]: non-finite value at sample {first}")
    return a


def validate_log(log: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Check ``log`` against the schema above and return a float copy.

    Raises :class:`LogError` naming the first offending key. Unknown extra
    keys are kept unchanged (producers may add diagnostics).
    """
    missing = [k for k in REQUIRED_KEYS if k not in log]
    if missing:
        raise LogError(f"log: missing required keys {missing}")
    t = np.asarray(log["t"], dtype=float).reshape(-1)
    n = t.shape[0]
    if n < 2:
        raise LogError(f"log['t']: need at least 2 samples, got {n}")
    out: dict[str, np.ndarray] = dict(log)
    for key, cols in REQUIRED_KEYS.items():
        out[key] = _check_array(key, log[key], cols, n, allow_nan=False)
    for key, cols in OPTIONAL_KEYS.items():
        if key in log:
            out[key] = _check_array(key, log[key], cols, n,
                                    allow_nan=key in _NAN_ALLOWED)
    if not np.all(np.diff(out["t"]) > 0):
        raise LogError("log['t']: must be strictly increasing")
    if "human_q" in out and (out["human_q"].shape[1]
                             != out["human_joint_torque"].shape[1]):
        raise LogError("log['human_q']: must have as many columns as "
                       "log['human_joint_torque']")
    a = out["alpha"]
    if np.any((a < -1e-9) | (a > 1 + 1e-9)):
        raise LogError("log['alpha']: must lie in [0, 1]")
    return out


def sample_period(log: Mapping[str, np.ndarray]) -> float:
    """Median sample period of ``log['t']`` [s]."""
    return float(np.median(np.diff(np.asarray(log["t"], dtype=float))))


def save_log(path: str | Path, log: Mapping[str, np.ndarray]) -> Path:
    """Validate and write ``log`` as a compressed ``.npz``."""
    path = Path(path)
    np.savez_compressed(path, allow_pickle=False, **validate_log(log))
    return path


def load_log(path: str | Path) -> dict[str, np.ndarray]:
    """Read a ``.npz`` log and validate it."""
    with np.load(Path(path), allow_pickle=False) as data:
        return validate_log({k: data[k] for k in data.files})
