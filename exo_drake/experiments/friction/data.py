"""The data of friction identification (Section II-C, eq. 14): a
recording (:class:`FrictionData`) and its least-squares fit per joint
(:class:`JointFit`, a Table III row; :class:`FrictionResult`). Fitted by
:func:`exo_drake.experiments.friction.identification.identify_friction`, checked by
:mod:`exo_drake.experiments.friction.checks`."""

from __future__ import annotations

import dataclasses as dc

import numpy as np


@dc.dataclass
class FrictionData:
    """A friction-identification recording at a constant sample period.

    ``q``, ``tau_motor``: (N, 4) [LH, LK, RH, RK] rad / Nm; ``v`` (N, 4)
    rad/s or ``None`` (differentiated from ``q``); ``theta0`` (N,) backpack
    pitch (0 when hung level); ``segment`` (N,) integer id of contiguous
    recordings (one per amplitude) -- derivatives never cross a segment;
    ``load`` (N,) vertical force on both feet together [N] where the log
    has it (LCM statuses), else ``None``; ``notes``: what reading the log
    skipped (corrupt regions, dropped messages), for the report.
    """

    t: np.ndarray
    q: np.ndarray
    tau_motor: np.ndarray
    v: np.ndarray | None = None
    theta0: np.ndarray | None = None
    segment: np.ndarray | None = None
    source: str = ""
    load: np.ndarray | None = None
    notes: tuple = ()

    def __post_init__(self):
        self.t = np.asarray(self.t, dtype=float).reshape(-1)
        n = self.t.shape[0]
        self.q = _arr(self.q, (n, 4), "q")
        self.tau_motor = _arr(self.tau_motor, (n, 4), "tau_motor")
        if self.v is not None:
            self.v = _arr(self.v, (n, 4), "v")
        self.theta0 = (np.zeros(n) if self.theta0 is None
                       else _arr(self.theta0, (n,), "theta0"))
        self.segment = (np.zeros(n, dtype=int) if self.segment is None
                        else np.asarray(self.segment).astype(int).reshape(n))
        if self.load is not None:
            self.load = _arr(self.load, (n,), "load")

    def concatenate(self, other: "FrictionData") -> "FrictionData":
        """Both recordings, ``other``'s segments renumbered after ours."""
        off = int(self.segment.max()) + 1 if self.segment.size else 0
        v = (None if self.v is None or other.v is None
             else np.vstack([self.v, other.v]))
        load = (None if self.load is None or other.load is None
                else np.r_[self.load, other.load])
        return FrictionData(np.r_[self.t, other.t], np.vstack([self.q, other.q]),
                            np.vstack([self.tau_motor, other.tau_motor]), v,
                            np.r_[self.theta0, other.theta0],
                            np.r_[self.segment, other.segment + off],
                            self.source or other.source, load,
                            (*self.notes, *other.notes))


def _arr(x, shape, name) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape != shape:
        raise ValueError(f"FrictionData.{name}: expected shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"FrictionData.{name}: non-finite values")
    return a


@dc.dataclass
class JointFit:
    """Least-squares result of one joint (a Table III row)."""

    joint: str
    c0: float
    c1: float
    r2: float
    n_samples: int


@dc.dataclass
class FrictionResult:
    fits: dict[str, JointFit]
    include_rotor: bool
    cutoff_hz: float
    filtering: str = "equation"
    warnings: list[str] = dc.field(default_factory=list)  # checks forced past
    notes: list[str] = dc.field(default_factory=list)     # what was skipped

    def to_dict(self) -> dict:
        return {"include_rotor": self.include_rotor, "cutoff_hz": self.cutoff_hz,
                "filtering": self.filtering, "warnings": list(self.warnings),
                "notes": list(self.notes),
                "joints": {k: dc.asdict(f) for k, f in self.fits.items()}}
