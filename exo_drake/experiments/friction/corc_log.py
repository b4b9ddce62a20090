"""A friction chirp recorded by CORC itself: its X2 CSV log as
:class:`~exo_drake.experiments.friction.data.FrictionData`.

CORC (CANOpenRobotController, read at 1d8dc3c746d86cb284a5a7501d62a32d99d67609;
docs/x2.md, "Facts carried over") logs with its ``LogHelper``: a file
``spdlogs/<robot>/<dd-mm-YYYY_HH-MM-SS>.csv`` (apps/X2DemoMachine/
X2DemoMachine.cpp:41) whose first line is the header, each variable's name
or, for a vector, ``name_1, ..., name_n`` (core/LogHelper.h:84-95,
205-223), and then one line per cycle, the values as ``std::to_string``
writes them (fixed, 6 decimals; LogHelper.h:102-122), everything joined by
``", "``. The X2 demo logs these columns, in order (X2DemoMachine.cpp:45-69):

    time, mode, JointPositions_1-4, JointVelocities_1-4, JointTorques_1-4,
    DesiredJointTorques_1-4, DesiredJointVelocities_1-4,
    JointTorquesViaGauges_1-4, gravitationTorque_*, FrictionTorque_*,
    InteractionForces_*, SmoothedInteractionForces_*,
    EstimatedAcceleration_*, BackPackAngle, BackPackAngularVelocity,
    enableJoints_1-4, greenButton, redButton, yellowButton, blueButton,
    GroundReactionForces_1-2, GRFThresholds_*,
    JointVelDerivativeCutOffFreq, BackpackVelDerivativeCutOffFreq,
    DynamicParametersCutOffFreq

of which this reader uses ``time`` (s since the state machine's start,
X2DemoMachine.cpp:90-92), ``mode`` (X2DemoState's controller mode),
``JointPositions``/``JointVelocities`` (rad, rad/s; joint order LH, LK, RH,
RK = CORC's joint index), ``DesiredJointTorques`` (Nm, what the state
passed to ``setTorque``), ``BackPackAngle`` and ``GroundReactionForces``
(optional); columns are found by name, so another CORC state machine that
logs these names with ``LogHelper`` reads too.

**Pairing.** CORC's cycle (core/stateMachine/StateMachine.cpp:111-134)
reads the robot (``hwStateUpdate`` -> ``updateRobot``), runs the state's
``during`` (which sets the torque) and then records the line. So line j
holds the angles measured at the start of cycle j and the torque set in
cycle j, which acts from then until cycle j+1 sets the next: the motor
torque acting when line j was measured is line j−1's, and sample j is

    t_j, q_j, q̇_j, θ0_j from line j;  τ_motor,j = DesiredJointTorques_{j−1}

-- the same pairing as an LCM log's (the command answering the previous
status, :mod:`~exo_drake.experiments.friction.log`). The drive's own
torque (``JointTorques``, 0x6077) is not used: eq. 14's τ_motor is the
commanded torque, as in every other recording of the project. Lines of
X2DemoState's velocity modes (``mode`` 2 and 4, X2DemoState.cpp:50-55,
69-78: the drive runs its velocity loop, the desired torque is not what it
applies) are dropped. A dropped line, a time that does not increase, or a
gap of more than 1.5 sample periods ends a segment (derivatives never cross
one); a line with the wrong number of values or a value that is not a
finite number (an unfinished last line of a killed run) is dropped and
counted, and the counts go into ``FrictionData.notes``.

**Signs and offsets** are those of the X2's network config
(``models/x2_can.yaml`` ``conventions``, :class:`~exo_drake.hardware.x2.
units.Units` ``from_corc_*``, the bridge's): CORC's joint angles are the
project's (hip + flexion, knee 0 straight and negative in flexion), its
backpack angle is pi/2 upright (θ0 = angle − pi/2), its ground reaction
forces are the load on each foot.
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
