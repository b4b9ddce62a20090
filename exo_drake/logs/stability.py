"""Is a closed-loop run stable? The criterion of ``exo-drake tune`` (Section III-B).

Measured on the logged motor command after the start-up: **chatter** (power
share above ``cutoff_hz`` = 30 Hz > ``max_hf_share`` = 0.20), **jumps** (share
of ticks with a change > ``jump_nm`` = 20 Nm > ``max_jump_share`` = 0.05),
**riding the limit** (share at the eq. 25 limit > ``max_saturated_share`` =
0.02) and any **QP fault** (``QP_FAILED``, ``SPEED_LIMITED``). The runs that
set the thresholds: docs/tuning.md. :func:`stability_indicators`,
:func:`verdict` (pure numpy).
"""

from __future__ import annotations

import dataclasses as dc
from typing import Mapping

import numpy as np

from exo_drake.ports import Fault

QP_FAULTS = int(Fault.QP_FAILED | Fault.SPEED_LIMITED)


@dc.dataclass(frozen=True)
class StabilityCriterion:
    """Thresholds of :func:`verdict` (module docstring)."""

    jump_nm: float = 20.0
    max_jump_share: float = 0.05
    cutoff_hz: float = 30.0
    max_hf_share: float = 0.20
    max_saturated_share: float = 0.02
    discard_s: float = 1.0         # start-up left out

    def __post_init__(self) -> None:
        for name in ("jump_nm", "cutoff_hz"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name}: must be > 0, got {v!r}")
        for name in ("max_jump_share", "max_hf_share", "max_saturated_share"):
            v = getattr(self, name)
            if not (np.isfinite(v) and 0 < v < 1):
                raise ValueError(f"{name}: must be in (0, 1), got {v!r}")
        if not (np.isfinite(self.discard_s) and self.discard_s >= 0):
            raise ValueError(f"discard_s: must be >= 0 s, got {self.discard_s!r}")


def stability_indicators(log: Mapping[str, np.ndarray], *, period: float,
                         torque_max: float,
                         criterion: StabilityCriterion = StabilityCriterion()
                         ) -> dict:
    """The four indicators of the module docstring over the ticks after
    ``criterion.discard_s``: ``hf_share``, ``jump_share``,
    ``saturated_share``, ``qp_fault_ticks`` and ``ticks`` (None for the
    shares when fewer than 16 ticks remain)."""
    t = np.asarray(log["t"], float)
    keep = t >= t[0] + criterion.discard_s if len(t) else np.zeros(0, bool)
    u = np.asarray(log["motor_torque"], float)[:len(t)][keep]
    fault = np.asarray(log["fault"]).reshape(-1)[:len(t)][keep].astype(np.int64)
    out = {"ticks": int(len(u)),
           "qp_fault_ticks": int(np.count_nonzero(fault & QP_FAULTS))}
    if len(u) < 16:
        return out | {"hf_share": None, "jump_share": None,
                      "saturated_share": None}
    x = u - u.mean(axis=0)
    # One column at a time (the same values as along axis 0 at once): the
    # transform's complex temporaries of all four were 5 MB of a 65 s
    # trial's memory peak (docs/performance.md, "A trial without numba").
    power = np.empty((len(x) // 2 + 1, x.shape[1]))
    for j in range(x.shape[1]):
        power[:, j] = np.abs(np.fft.rfft(x[:, j])) ** 2
    f = np.fft.rfftfreq(len(x), period)
    total = float(power.sum())
    hf = float(power[f > criterion.cutoff_hz].sum() / total) if total > 0 \
        else 0.0
    jumps = np.abs(np.diff(u, axis=0)).max(axis=1)
    at = np.any(np.abs(u) >= torque_max - 1e-6, axis=1)
    return out | {"hf_share": hf,
                  "jump_share": float(np.mean(jumps > criterion.jump_nm)),
                  "saturated_share": float(np.mean(at))}


def verdict(ind: Mapping, criterion: StabilityCriterion = StabilityCriterion()
            ) -> tuple[bool, list[str], float]:
    """(stable, the indicators that tripped, the worst indicator as a
    fraction of its threshold: > 1 unstable). Too short a run is unstable
    ("too short")."""
    if ind.get("hf_share") is None:
        return False, ["too short"], float("inf")
    ratios = {"chatter": ind["hf_share"] / criterion.max_hf_share,
              "jumps": ind["jump_share"] / criterion.max_jump_share,
              "limit": ind["saturated_share"] / criterion.max_saturated_share}
    tripped = [k for k, r in ratios.items() if r > 1.0]
    worst = max(ratios.values())
    if ind["qp_fault_ticks"] > 0:
        tripped.append("qp faults")
        worst = max(worst, 1.0 + ind["qp_fault_ticks"])
    return not tripped, tripped, float(worst)
