"""The chirp of the friction experiment, Section II-C, eq. 12: its
amplitudes, its period and its torque. The rig
(:mod:`exo_drake.experiments.friction.rig`) drives it, the identification
(:mod:`exo_drake.experiments.friction.identification`) fits what it
recorded; apart from both, so that a worker that runs a chirp does not load
the identification (docs/performance.md)."""

from __future__ import annotations

import numpy as np

AMPLITUDES = (7.5, 10.0, 12.5, 15.0)  # Nm, Section II-C

CHIRP_T = 60.0  # s, Section II-C


def chirp_torque(t: np.ndarray | float, amplitude: float,
                 period: float = CHIRP_T) -> np.ndarray:
    """Eq. 12: ``A sin(6π t² / T)`` [Nm]."""
    t = np.asarray(t, dtype=float)
    return amplitude * np.sin(6.0 * np.pi * t ** 2 / period)
