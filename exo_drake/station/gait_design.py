"""The gait data and the construction parameters of the simulated person's
reference motion (``models/gait_reference.yaml``): the slow-walking
kinematics of Moissenet, Leboeuf & Armand (2019) at several Froude speeds as
Fourier series (:class:`JointShapes`) and the construction's parameters
(:class:`GaitDesign`); loaded with ``yaml_load_typed`` and checked once
(:func:`design_table`). The reference itself: :mod:`exo_drake.station.
gait_reference`."""

import dataclasses as dc
import math
from pathlib import Path
from typing import List

import numpy as np

from exo_drake.config import checker
from exo_drake.config.checker import Table, number, rule
from exo_drake.config.params import MODELS_DIR
from exo_drake.config.scenario_table import ScenarioError
from exo_drake.config.yaml_io import load_typed_yaml

DEFAULT_GAIT_FILE = MODELS_DIR / "gait_reference.yaml"


class GaitError(ScenarioError):
    """The gait design (the scenario's ``person.gait_file``) cannot be read,
    is infeasible or has a design parameter out of range."""


@dc.dataclass
class JointShapes:
    """The data's three curves at one Froude speed: Fourier coefficients
    [a0, a1, b1, ..., aK, bK] in degrees of y(φ) = a0 + Σ a_k cos(2πkφ) +
    b_k sin(2πkφ), φ in [0, 1) from foot strike."""

    froude: float = 0.0
    hip: List[float] = dc.field(default_factory=list)     # flexion
    knee: List[float] = dc.field(default_factory=list)    # flexion
    ankle: List[float] = dc.field(default_factory=list)   # dorsiflexion


@dc.dataclass
class GaitDesign:
    """Data and construction parameters (``models/gait_reference.yaml``)."""

    source: str = ""            # citation of the data (documentation)
    licence: str = ""
    shapes: List[JointShapes] = dc.field(default_factory=list)
    min_knee_flexion_deg: float = 3.0
    swing_clearance: float = 0.005      # m, footplate over the ground in swing
    foot_flat_band_deg: float = 3.0
    trunk_pitch_deg: float = 0.0        # upright (hands on the rails)
    samples_per_stride: int = 1200
    smoothing_time: float = 0.01        # s, Gaussian sigma on the samples
    # Standing postures ("stand", "stand_left").
    stand_knee_flexion_deg: float = 5.0
    stand_ankle_behind_hip: float = 0.0   # m, stance ankle behind the hip
    stand_lifted_hip_deg: float = 25.0
    stand_lifted_knee_deg: float = -45.0


def load_gait_design(path: str | Path | None = None) -> GaitDesign:
    """The gait design of ``path`` (default models/gait_reference.yaml),
    checked (:func:`design_table`); :class:`GaitError`, one line naming
    ``person.gait_file`` and the file, if it cannot be read or checked."""
    path = Path(path) if path else DEFAULT_GAIT_FILE
    if not path.is_file():
        raise GaitError(f"person.gait_file: {path} does not exist")
    try:
        d = load_typed_yaml(GaitDesign, path=path, defaults=GaitDesign())
    except ValueError as e:
        raise GaitError(f"person.gait_file {path}: {e}") from e
    validate_design(d)
    return d


def _fourier_ok(c) -> bool:
    return len(c) % 2 == 1 and len(c) >= 3 and all(math.isfinite(x) for x in c)


def design_table(d: GaitDesign) -> Table:
    """The rows :func:`validate_design` checks (each shape's by its Froude
    speed)."""
    return (
        ("shapes", rule(
            lambda shapes, _: (lambda fr: all(0 < a < b for a, b in
                                              zip(fr, fr[1:]))
                               and (not fr or fr[0] > 0))(
                [s.froude for s in shapes]),
            lambda shapes, _: "Froude speeds must be positive and increasing, "
                              f"got {[s.froude for s in shapes]}")),
        *((f"shapes.{i}.{j}", rule(
            lambda c, _: _fourier_ok(c),
            "must be 2K+1 finite Fourier coefficients [a0, a1, b1, ...]",
            names=(f"shapes[{s.froude}].{j}",)))
          for i, s in enumerate(d.shapes) for j in ("hip", "knee", "ankle")),
        ("min_knee_flexion_deg", number(0, 30, lo_open=True, hi_open=True,
                                        unit=" deg")),
        ("swing_clearance", number(0, 0.05, unit=" m")),
        ("foot_flat_band_deg", number(0, 8, lo_open=True, unit=" deg")),
        ("trunk_pitch_deg", number(-30, 30)),
        ("smoothing_time", number(0, 0.05, unit=" s")),
        ("stand_ankle_behind_hip", number(-0.3, 0.3, unit=" m")),
        ("samples_per_stride", number(100, 5000)),
    )


def validate_design(d: GaitDesign) -> GaitDesign:
    """``d``, or :class:`GaitError` naming the first field out of range."""
    return checker.check(d, design_table(d), GaitError, prefix="gait.")


def fourier(coeffs, phi):
    """y(φ) of the coefficients [a0, a1, b1, ...] (JointShapes)."""
    c = np.asarray(coeffs, float)
    phi = np.asarray(phi, float)
    y = np.full(phi.shape, c[0])
    for k in range(1, (len(c) - 1) // 2 + 1):
        w = 2 * np.pi * k * phi
        y = y + c[2 * k - 1] * np.cos(w) + c[2 * k] * np.sin(w)
    return y
