"""A run's motion and interaction torques in OpenSim's storage format.

Text Storage files (a header closed by ``endheader``, a tab-separated label
line starting with ``time``, one line per row): :func:`coordinates_table`
(``.mot``, degrees: the person's ``human_q`` and the exo's ``q``, OpenSim's
coordinate names with **this project's signs**, stated in the header) and
:func:`torques_table` (``.sto``, N m: ground truth, felt, estimate, the
paper's basis, the motor command). Format and columns:
docs/architecture.md, "Experiments and analysis".
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from exo_drake.logs.log_schema import HUMAN_JOINTS, LEGS, human_column

SIGN_NOTE = ("signs of this project: hip + flexion; knee 0 straight, "
             "- flexion; ankle + dorsiflexion; backpack + top tipped "
             "backward (reclining)")
_PERSON = {"hip": "hip_flexion", "knee": "knee_angle", "ankle": "ankle_angle"}
_EXO = ("exo_backpack_tilt", "exo_hip_flexion_l", "exo_knee_angle_l",
        "exo_hip_flexion_r", "exo_knee_angle_r")
_JOINTS4 = ("hip_flexion_l", "knee_angle_l", "hip_flexion_r", "knee_angle_r")
# log key -> column prefix of the torque table
TORQUE_SERIES = (("tau_int_true", "tau_int_true"),
                 ("tau_int_joint_true", "tau_int_felt"),
                 ("tau_int_estimate", "tau_int_estimate"),
                 ("tau_int_estimate_wb", "tau_int_paper_basis"))


def _person_columns(n: int) -> list[tuple[str, int]]:
    """OpenSim-style names of the person's ``human_q`` columns (4 or 6:
    [LH LK (LA) RH RK (RA)]) and their column index."""
    return [(f"{_PERSON[joint]}_{leg[0]}", human_column(leg, joint, n))
            for leg in LEGS for joint in HUMAN_JOINTS[n]]


def coordinates_table(log: Mapping[str, np.ndarray]) -> pd.DataFrame:
    """``time`` and every coordinate in degrees (module doc)."""
    t = np.asarray(log["t"], dtype=float)
    cols: dict[str, np.ndarray] = {"time": t}
    if "human_q" in log:
        hq = np.asarray(log["human_q"], dtype=float)
        for name, k in _person_columns(hq.shape[1]):
            cols[name] = np.degrees(hq[:, k])
    q = np.asarray(log["q"], dtype=float)
    for k, name in enumerate(_EXO):
        cols[name] = np.degrees(q[:, k])
    return pd.DataFrame(cols)


def torques_table(log: Mapping[str, np.ndarray]) -> pd.DataFrame:
    """``time``, the interaction torques of ``TORQUE_SERIES`` at the four
    exo joints and the motor command, N m (module doc)."""
    t = np.asarray(log["t"], dtype=float)
    cols: dict[str, np.ndarray] = {"time": t}
    for key, prefix in TORQUE_SERIES:
        if key not in log:
            continue
        x = np.asarray(log[key], dtype=float)[:, 1:5]   # drop θ0's entry
        for k, j in enumerate(_JOINTS4):
            cols[f"{prefix}_{j}"] = x[:, k]
    u = np.asarray(log["motor_torque"], dtype=float)
    for k, j in enumerate(_JOINTS4):
        cols[f"motor_torque_{j}"] = u[:, k]
    return pd.DataFrame(cols)


def write_storage(path: str | Path, table: pd.DataFrame, *, in_degrees: bool,
                  comments: Sequence[str] = ()) -> Path:
    """``table`` (first column ``time`` [s]) as an OpenSim storage file
    (module doc); non-finite values are written as ``NaN``, which OpenSim
    reads as not-a-number. ``ValueError`` if the first column is not
    ``time`` or a label holds whitespace."""
    path = Path(path)
    if list(table.columns[:1]) != ["time"]:
        raise ValueError(f"write_storage: the first column must be 'time', "
                         f"got {list(table.columns[:1])}")
    for c in table.columns:
        if not isinstance(c, str) or not c or any(ch.isspace() for ch in c):
            raise ValueError(f"write_storage: column label {c!r} must be a "
                             "non-empty string without whitespace")
    header = [path.stem, "version=1", f"nRows={len(table)}",
              f"nColumns={table.shape[1]}",
              f"inDegrees={'yes' if in_degrees else 'no'}",
              *(c.replace("\n", " ") for c in comments), "endheader"]
    body = table.to_csv(sep="\t", index=False, float_format="%.8g",
                        na_rep="NaN", lineterminator="\n")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(header) + "\n" + body)
    return path


def write_run_storage(log: Mapping[str, np.ndarray], out_dir: str | Path, *,
                      name: str, source: str = "") -> dict[str, Path]:
    """The two files of a log in ``out_dir``: ``<name>_coordinates.mot``
    and ``<name>_interaction_torques.sto``; returns ``{"mot": path, "sto":
    path}``."""
    out = Path(out_dir)
    src = [f"source: {source}"] if source else []
    mot = write_storage(out / f"{name}_coordinates.mot", coordinates_table(log),
                        in_degrees=True, comments=[
                            *src, "exo_drake: the person's and the exo's "
                            "sagittal coordinates [deg] at the control rate",
                            SIGN_NOTE])
    sto = write_storage(out / f"{name}_interaction_torques.sto",
                        torques_table(log), in_degrees=False, comments=[
                            *src, "exo_drake: interaction torques (the user "
                            "on the exo) and the motor command [N m] at the "
                            "exo's joints",
                            "tau_int_true: ground truth (cuffs, stance "
                            "coordinates); tau_int_felt: the moment of the "
                            "person's wrenches at each joint; "
                            "tau_int_estimate: the controller's own estimate; "
                            "tau_int_paper_basis: the whole-body estimate "
                            "(the basis of the paper's Table VI)"])
    return {"mot": mot, "sto": sto}
