"""Two-axis load cells between the person's shoe and each exo footplate
(a sensor option, not on the X2): what they read and how they err.

Each footplate carries the person's shoe on a top plate to which the foot
strap is fixed, on a two-axis load cell. The cell reads the force the
person's foot puts on the footplate, shoe and strap together: L = [F_x,
F_z] per side (world x forward, z up, N; the person pushing down reads
F_z < 0). With the force plate under the footplate (the ground's force G
on it) the exo's own ankle force follows: Γ = G + L, the exo's part of the
load (the controller's estimator, :func:`~exo_drake.control.blocks.
estimator.exo_ankle_forces_core`).

Errors, after a three-axis strain-gauge force sensor's data sheet class
(ME-Meßsysteme's accuracy note for multi-axis sensors: crosstalk about 1 %
of the nominal load into the other axes; an accuracy class of 0.5 % of the
nominal load): range ``range_n`` (2 kN: a heavy subject's impact on one
foot), a constant offset per axis drawn uniformly within ±``accuracy``
× range (a zero that drifts between tare and trial), a crosstalk of
``crosstalk`` × the other axis's force with a sign drawn per axis, and
Gaussian noise of ``noise_std`` N per sample (the reading of a bridge
through its amplifier). The draws are seeded by the scenario's seed, the
noise on its own channel (sensors.NOISE_BLOCK blocks), so a trial's
readings are reproducible.

One implementation: :func:`load_cell_core` (compiled) on a
:class:`LoadCellModel`; the sensor sampler (:mod:`exo_drake.station.
sensors`) calls it each sample with the shoe and strap forces of the same
contact and ground-truth pass. Without load cells the readings are NaN
(the LCM status says so with ``has_load_cells``; the controller falls back
to the paper's α and γ).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from exo_drake.config.scenario import LoadCellOptions
from exo_drake.dynamics.jit import C1, R1, config_array, core, kernel, record

# The seeded draws of the offsets and crosstalk signs (the noise is the
# sampler's channel CH_LOAD_CELL).
_DRAW_CHANNEL = 61


class LoadCellModel(NamedTuple):
    """A load cell's errors (module docstring; :meth:`make`)."""

    present: bool
    noise_std: float         # N per axis and sample
    offset: np.ndarray       # (4) N: [left x, left z, right x, right z]
    crosstalk: np.ndarray    # (4) fraction of the other axis, signed

    @classmethod
    def make(cls, *, present: bool, seed: int = 0, range_n: float = 2000.0,
             accuracy: float = 0.005, crosstalk: float = 0.01,
             noise_std: float = 2.0) -> "LoadCellModel":
        """The errors drawn for ``seed`` (the numbers checked where the
        scenario was loaded: ``sensors.load_cells``)."""
        rng = np.random.default_rng([int(seed), _DRAW_CHANNEL])
        offset = rng.uniform(-1.0, 1.0, 4) * accuracy * range_n
        sign = np.where(rng.uniform(-1.0, 1.0, 4) < 0.0, -1.0, 1.0)
        return cls(bool(present), float(noise_std), config_array(offset),
                   config_array(crosstalk * sign))

    @classmethod
    def from_options(cls, options: LoadCellOptions, *,
                     seed: int = 0) -> "LoadCellModel":
        """The load cells a scenario's ``sensors.load_cells`` describes
        (absent unless ``enabled``)."""
        return cls.make(present=options.enabled, seed=seed,
                        range_n=options.range_n, accuracy=options.accuracy,
                        crosstalk=options.crosstalk,
                        noise_std=options.noise_std)


LOAD_CELL_T = record(LoadCellModel, offset=1, crosstalk=1)


@core
def load_cell_core(model, shoe, strap, noise):
    """The four readings [L_x, L_z] per side (module docstring) from the
    shoe's force on each footplate ``shoe`` (6: per side [F_x, F_z, M]),
    the strap's force on the exo's foot ``strap`` (4: per side [F_x,
    F_z]) and unit Gaussian ``noise`` (4); NaN without load cells."""
    out = np.empty(4)
    if not model.present:
        for i in range(4):
            out[i] = math.nan
        return out
    true = np.empty(4)
    for s_ in range(2):
        true[2 * s_] = shoe[3 * s_] + strap[2 * s_]
        true[2 * s_ + 1] = shoe[3 * s_ + 1] + strap[2 * s_ + 1]
    for i in range(4):
        other = true[i + 1] if i % 2 == 0 else true[i - 1]
        out[i] = (true[i] + model.crosstalk[i] * other + model.offset[i]
                  + model.noise_std * noise[i])
    return out


@kernel(C1(LOAD_CELL_T, R1, R1, R1))
def load_cell_reading(model, shoe, strap, noise):
    """Kernel of :func:`load_cell_core`."""
    return load_cell_core(model, shoe, strap, noise)
