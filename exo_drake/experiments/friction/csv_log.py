"""The CSV form of a friction recording (``experiment friction --from-log
FILE.csv``, and each simulated chirp's ``chirp_<leg>.csv``): the columns of
:data:`CSV_COLUMNS_DOC`, read into and written from
:class:`~exo_drake.experiments.friction.data.FrictionData`."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from exo_drake.experiments.friction.data import FrictionData

SHORT = ("LH", "LK", "RH", "RK")  # CSV column suffixes, joint order
CSV_COLUMNS_DOC = """\
CSV friction log (one header row, comma separated, SI units):
  t                          s, constant sample period
  q_LH, q_LK, q_RH, q_RK     rad, joint angles (hip + flexion,
                             knee 0 straight, negative flexion)
  tau_motor_LH .. _RK        Nm, commanded motor torque
optional:
  v_LH .. v_RK               rad/s (else: nine-point difference of q, 10 Hz)
  theta0                     rad, backpack pitch (else 0: hung level)
  segment                    integer id of contiguous recordings
Joint order and suffixes: LH left hip, LK left knee, RH right hip, RK right knee.
"""


def load_friction_csv(path: str | Path) -> FrictionData:
    """Read a CSV log with the columns of ``CSV_COLUMNS_DOC``."""
    path = Path(path)
    with path.open(newline="") as f:
        reader = csv.reader(f)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise ValueError(f"{path}: empty file") from None
        rows = [r for r in reader if r and any(c.strip() for c in r)]
    col = {h: i for i, h in enumerate(header)}
    need = ["t"] + [f"q_{s}" for s in SHORT] + [f"tau_motor_{s}" for s in SHORT]
    missing = [c for c in need if c not in col]
    if missing:
        raise ValueError(f"{path}: missing columns {missing}\n{CSV_COLUMNS_DOC}")
    try:
        data = np.array([[float(x) for x in r] for r in rows], dtype=float)
    except ValueError as e:
        raise ValueError(f"{path}: non-numeric value ({e})") from e
    if data.ndim != 2 or data.shape[0] < 20:
        raise ValueError(f"{path}: need at least 20 rows, got {data.shape[0]}")
    g = lambda names: data[:, [col[c] for c in names]]  # noqa: E731
    v = (g([f"v_{s}" for s in SHORT]) if all(f"v_{s}" in col for s in SHORT)
         else None)
    return FrictionData(
        data[:, col["t"]], g([f"q_{s}" for s in SHORT]),
        g([f"tau_motor_{s}" for s in SHORT]), v,
        data[:, col["theta0"]] if "theta0" in col else None,
        data[:, col["segment"]] if "segment" in col else None,
        source=str(path))


def save_friction_csv(path: str | Path, data: FrictionData) -> Path:
    """Write ``data`` in the CSV format of ``CSV_COLUMNS_DOC``."""
    path = Path(path)
    header = (["t"] + [f"q_{s}" for s in SHORT]
              + [f"tau_motor_{s}" for s in SHORT])
    cols = [data.t[:, None], data.q, data.tau_motor]
    if data.v is not None:
        header += [f"v_{s}" for s in SHORT]
        cols.append(data.v)
    header += ["theta0", "segment"]
    cols += [data.theta0[:, None], data.segment[:, None].astype(float)]
    arr = np.hstack(cols)
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for r in arr:
            w.writerow([f"{x:.9g}" for x in r])
    return path
