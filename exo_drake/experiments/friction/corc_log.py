"""A friction chirp recorded by CORC itself: its X2 CSV log as
:class:`~exo_drake.experiments.friction.data.FrictionData`.

Columns are found by name in ``LogHelper``'s header (``time``, ``mode``,
``JointPositions_1-4``, ``JointVelocities_1-4``, ``DesiredJointTorques_1-4``,
``BackPackAngle``, optional ``GroundReactionForces_1-2``). Sample j pairs
line j's angles with line j−1's desired torque (CORC records after the
state set the torque); lines of the velocity modes (``mode`` 2, 4) are
dropped; a dropped line, a non-increasing time or a gap > 1.5 periods ends
a segment; bad lines are counted in ``FrictionData.notes``. Signs and
offsets are the X2 network config's (:class:`~exo_drake.hardware.x2.units.Units`).
CORC's file format with its source lines: docs/architecture.md,
"Experiments and analysis".
"""

from __future__ import annotations

import dataclasses as dc
import math
from pathlib import Path

import numpy as np

from exo_drake.experiments.friction.data import FrictionData
from exo_drake.hardware.x2.config import X2Config, load_x2_config
from exo_drake.hardware.x2.units import Units

NUM_JOINTS = 4
MIN_SAMPLES = 20
VELOCITY_MODES = (2, 4)   # X2DemoState.cpp:50-55 (zero velocity), 69-78 (sin velocity)
_VECTORS = {"q": "JointPositions", "v": "JointVelocities",
            "tau": "DesiredJointTorques"}
CORC_REQUIRED = ["time"] + [f"{name}_{i}" for name in _VECTORS.values()
                            for i in range(1, NUM_JOINTS + 1)]


@dc.dataclass
class CorcSummary:
    """What reading a CORC log kept and dropped."""

    lines: int = 0            # data lines in the file
    bad_lines: int = 0        # wrong value count or not finite numbers
    velocity_mode: int = 0    # lines of a velocity-control mode
    not_increasing: int = 0   # lines whose time is not after the previous
    segments: int = 0
    first_error: str = ""

    def describe(self, n: int) -> str:
        """One line on reading the log (``n`` samples kept)."""
        return (f"CORC X2 log: {self.lines} lines, {n} samples in "
                f"{self.segments} segment(s); {self.bad_lines} malformed, "
                f"{self.velocity_mode} in a velocity mode, "
                f"{self.not_increasing} out of time order")

    def notes(self) -> list[str]:
        out = []
        if self.bad_lines:
            out.append(f"{self.bad_lines} malformed line(s) of the CORC log "
                       f"dropped (first: {self.first_error})")
        if self.velocity_mode:
            out.append(f"{self.velocity_mode} line(s) in a velocity-control "
                       f"mode {VELOCITY_MODES} dropped")
        if self.not_increasing:
            out.append(f"{self.not_increasing} line(s) whose time did not "
                       "increase dropped")
        return out


def split_header(line: str) -> list[str]:
    """The column names of a LogHelper header line."""
    return [h.strip() for h in line.strip().split(",")]


def is_corc_header(header: list[str]) -> bool:
    """Whether a CSV header is a CORC X2 log's (it names the joint
    positions as LogHelper does)."""
    return "JointPositions_1" in header and "time" in header


def load_corc_csv(path: str | Path, *, x2_config: X2Config | None = None
                  ) -> tuple[FrictionData, CorcSummary]:
    """The friction recording of a CORC X2 CSV log (module doc);
    ``x2_config``: the signs and offsets (default ``models/x2_can.yaml``).
    ``ValueError`` (one line, naming the file) when it cannot be used."""
    path = Path(path)
    units = Units(x2_config or load_x2_config())
    with path.open() as f:
        first = f.readline()
        if not first.strip():
            raise ValueError(f"{path}: empty file (a CORC log starts with its "
                             "header line)")
        header = split_header(first)
        missing = [c for c in CORC_REQUIRED if c not in header]
        if missing:
            raise ValueError(f"{path}: not a CORC X2 log with the columns "
                             f"friction identification needs: missing "
                             f"{', '.join(missing)}")
        col = {h: i for i, h in enumerate(header)}
        summary = CorcSummary()
        rows: list[np.ndarray] = []
        for lineno, line in enumerate(f, start=2):
            if not line.strip():
                continue
            summary.lines += 1
            parts = line.split(",")
            try:
                if len(parts) != len(header):
                    raise ValueError(f"{len(parts)} values, the header has "
                                     f"{len(header)}")
                values = np.array([float(x) for x in parts])
                if not np.all(np.isfinite(values)):
                    raise ValueError("a value is not finite")
            except ValueError as e:
                summary.bad_lines += 1
                if not summary.first_error:
                    summary.first_error = f"line {lineno}: {e}"
                rows.append(np.array([]))   # ends the segment
                continue
            rows.append(values)
    return _samples(rows, col, units, summary, str(path))


def _samples(rows, col, units: Units, summary: CorcSummary, source: str):
    def vec(r, key):
        return r[[col[f"{_VECTORS[key]}_{i}"] for i in range(1, 5)]]

    mode_col = col.get("mode")
    grf = ([col[f"GroundReactionForces_{i}"] for i in (1, 2)]
           if all(f"GroundReactionForces_{i}" in col for i in (1, 2))
           else None)
    times = np.array([r[col["time"]] for r in rows if r.size])
    period = float(np.median(np.diff(times))) if times.size > 1 else 0.0
    out, seg_ids, seg, prev = [], [], 0, None
    last_t = -math.inf
    for r in rows:
        if r.size and mode_col is not None and int(r[mode_col]) in VELOCITY_MODES:
            summary.velocity_mode += 1
            r = np.array([])
        if r.size and r[col["time"]] <= last_t:
            summary.not_increasing += 1
            r = np.array([])
        if r.size:
            last_t = r[col["time"]]
        if not r.size:
            prev = r
            continue
        if prev is None or not prev.size:
            prev = r                      # no torque acting yet: next line
            seg += 1
            continue
        t = r[col["time"]]
        if t - prev[col["time"]] > 1.5 * period:
            seg += 1
        theta0 = (units.from_corc_backpack(r[col["BackPackAngle"]])[0]
                  if "BackPackAngle" in col else 0.0)
        load = (float(np.sum(units.from_corc_grf(r[grf])))
                if grf is not None else math.nan)
        out.append((t, units.from_corc_joint(vec(r, "q")),
                    units.from_corc_joint(vec(r, "v")),
                    units.from_corc_joint(vec(prev, "tau")), float(theta0),
                    load))
        seg_ids.append(seg)
        prev = r
    if len(out) < MIN_SAMPLES:
        raise ValueError(f"{source}: {len(out)} usable samples (lines with "
                         f"the previous line's torque), need at least "
                         f"{MIN_SAMPLES}"
                         + (f"; {'; '.join(summary.notes())}"
                            if summary.notes() else ""))
    _, seg_ids = np.unique(np.asarray(seg_ids), return_inverse=True)
    summary.segments = int(seg_ids.max()) + 1
    return FrictionData(
        t=np.array([o[0] for o in out]), q=np.array([o[1] for o in out]),
        tau_motor=np.array([o[3] for o in out]),
        v=np.array([o[2] for o in out]),
        theta0=np.array([o[4] for o in out]), segment=seg_ids, source=source,
        load=None if grf is None else np.array([o[5] for o in out]),
        notes=tuple(summary.notes())), summary
