"""Checks of a friction-identification recording and of its fit (Section II-C).

* :func:`check_sampling`: ``t`` strictly increasing, one period per segment;
* :func:`chirp_problems`: a hung-exo chirp -- feet unloaded (``LOAD_MAX`` in
  95 % of samples), backpack still (``PITCH_RANGE_MAX``), each driven command
  a zero-mean chirp whose frequency rises (eq. 12);
* :func:`fit_problems`: c0, c1 >= 0 and R² >= ``R2_MIN`` (Table III: 0.94-0.96).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from exo_drake.experiments.friction.data import FrictionData, FrictionResult
from exo_drake.config.params import JOINT_NAMES

R2_MIN = 0.8             # below: eq. 14 does not describe the recording
LOAD_MAX = 50.0          # N on both feet together: the load-cell margin
PITCH_RANGE_MAX = 0.2    # rad: a hung backpack swings less than this
CHIRP_MEAN_MAX = 0.2     # |mean| / max |command| of a zero-mean chirp
CHIRP_RISE_MIN = 1.3     # zero crossings, second half / first half


class FrictionCheckError(ValueError):
    """The recording or its fit fails a check of the module doc."""


def _where(data: "FrictionData", i: int) -> str:
    row = (f", CSV row {i + 2}" if data.source.lower().endswith(".csv")
           else "")
    return f"sample {i}{row}"


def check_sampling(data: "FrictionData") -> None:
    """:class:`FrictionCheckError` unless ``t`` increases strictly with one
    sample period inside each segment (module doc)."""
    src = f"{data.source}: " if data.source else ""
    t = data.t
    if t.size < 2:
        raise FrictionCheckError(f"{src}t: need at least 2 samples")
    d = np.diff(t)
    bad = np.flatnonzero(d <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        what = ("constant" if np.all(d == 0) else
                f"not increasing at {_where(data, i)} (t = {t[i]:g} after "
                f"{t[i - 1]:g})")
        raise FrictionCheckError(f"{src}t: {what}; the samples must be in "
                                 "time order, one sample period apart")
    same = data.segment[1:] == data.segment[:-1]
    dt = float(np.median(d[same])) if same.any() else float(np.median(d))
    off = np.flatnonzero(same & (np.abs(d - dt) > 0.5 * dt))
    if off.size:
        i = int(off[0]) + 1
        raise FrictionCheckError(
            f"{src}t: the sample period changes at {_where(data, i)} "
            f"({d[i - 1]:g} s, median {dt:g} s); a gap must start a new "
            "segment (the CSV column 'segment')")


def chirp_problems(data: "FrictionData", joints: Sequence[int]) -> list[str]:
    """Why ``data`` is not a hung-exo chirp recording (module doc); empty
    if it is one."""
    out = []
    if data.load is not None:
        high = float(np.quantile(np.abs(data.load), 0.95))
        if high > LOAD_MAX:
            out.append(f"the feet carry load ({high:.0f} N in 5 % of the "
                       f"samples, more than {LOAD_MAX:g} N): the exo was not "
                       "hung by its backpack (a walking or standing log?)")
    pitch = float(np.ptp(data.theta0))
    if pitch > PITCH_RANGE_MAX:
        out.append(f"the backpack pitch ranges over {pitch:.2f} rad (more "
                   f"than {PITCH_RANGE_MAX:g}): the backpack was not held")
    for j in joints:
        name = JOINT_NAMES[j]
        for sid in np.unique(data.segment):
            tau = data.tau_motor[data.segment == sid, j]
            amp = float(np.max(np.abs(tau)))
            if tau.size < 40 or amp <= 0.5:
                continue
            if abs(float(np.mean(tau))) > CHIRP_MEAN_MAX * amp:
                out.append(f"{name}: the command has a mean of "
                           f"{np.mean(tau):.1f} Nm for a peak of {amp:.1f} Nm "
                           "-- not the zero-mean chirp of eq. 12")
                break
            half = tau.size // 2
            first = np.count_nonzero(np.diff(np.sign(tau[:half])) != 0)
            second = np.count_nonzero(np.diff(np.sign(tau[half:])) != 0)
            if second < CHIRP_RISE_MIN * max(first, 1):
                out.append(f"{name}: the command crosses zero {first} times "
                           f"in the first half of a recording and {second} in "
                           "the second -- eq. 12's chirp speeds up")
                break
    return out


def fit_problems(result: "FrictionResult") -> list[str]:
    """Coefficients that friction cannot have, fits that explain too
    little (module doc)."""
    out = []
    for name, f in result.fits.items():
        if not (math.isfinite(f.c0) and math.isfinite(f.c1)):
            out.append(f"{name}: no fit ({f.n_samples} usable samples)")
            continue
        if f.c0 < 0 or f.c1 < 0:
            out.append(f"{name}: c0 = {f.c0:.2f} Nm, c1 = {f.c1:.2f} Nm s -- "
                       "negative friction (it resists motion)")
        if not f.r2 >= R2_MIN:
            out.append(f"{name}: R² = {f.r2:.2f} below {R2_MIN:g}: eq. 14 "
                       "does not describe the recording")
    return out
