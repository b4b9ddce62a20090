"""The port contract between the plant side and the controller side.

The simulated station, the LCM hardware interface and both controller
Diagrams use exactly these names and sizes, so either side can be swapped;
on an LCM bus the two sides meet on the channels named here. Joint order:
left hip, left knee, right hip, right knee.
"""

from __future__ import annotations

import enum
import re

import numpy as np


def block_slices(blocks) -> dict[str, slice]:
    """name -> slice of a vector holding the (name, size) ``blocks`` one
    after the other, in order (a packed state or sample vector)."""
    out, i = {}, 0
    for name, n in blocks:
        out[name] = slice(i, i + n)
        i += n
    return out


# Plant side -> controller (station outputs == controller inputs).
SENSOR_PORTS = {
    "joint_position": 4,          # rad, encoders
    "joint_velocity": 4,          # rad/s
    "joint_torque_measured": 4,   # Nm, strain gauges, link side of the gearbox
    "backpack_pitch": 1,          # rad, IMU, theta0 (positive = reclining)
    "backpack_rate": 1,           # rad/s, IMU
    "grf_left": 2,                # N, [Fx forward, Fz up] on the left foot
    "grf_right": 2,               # N, [Fx forward, Fz up] on the right foot
}

# Plant side -> controller, optional: every plant side provides them (NaN
# when the robot has no such sensor); a controller takes them only if its
# configuration uses them (WECC's closed chain with the exo's own ankle
# forces). [Fx forward, Fz up] the person's foot (shoe and strap) applies
# to each footplate, N: two-axis load cells between shoe and footplate
# (station/load_cells.py).
LOAD_CELL_PORTS = {
    "load_cell_left": 2,
    "load_cell_right": 2,
}

# Controller -> plant side.
COMMAND_PORT = ("motor_torque", 4)  # Nm, commanded motor torque

# The same contract on an LCM bus (exo_status / exo_command messages).
STATUS_CHANNEL = "EXO_STATUS"
COMMAND_CHANNEL = "EXO_COMMAND"
DIAGNOSTICS_CHANNEL = "EXO_DIAGNOSTICS"  # exo_diagnostics, after each command
READY_CHANNEL = "EXO_READY"              # exo_ready, each side's handshake
X2_ROBOT_CHANNEL = "X2_ROBOT_STATUS"     # x2-bridge's robot-side state
DEFAULT_LCM_URL = "memq://null"   # in-process, no network, no robot
MESHCAT_HOST = "localhost"        # Meshcat serves this machine only
# LCM providers (lcm.c): UDP multicast, in-process queue, TCP queue, log file:
# any of them when named on the command line (--lcm-url) ...
LCM_URL = re.compile(r"^(udpm|memq|tcpq|file)://[^\s]*$")
# ... the two the project uses when read from a file (a scenario's
# lcm_buses): a multicast group and port with options, or an in-process
# queue (a file:// URL in a scenario would write or read any file).
FILE_LCM_URL = re.compile(r"^(udpm://[0-9.]{7,15}:[0-9]{1,5}(\?[A-Za-z0-9_=&]*)?"
                          r"|memq://[A-Za-z0-9_.\-]{0,64})$")

# Controller diagnostics (both controller Diagrams export all of them).
DIAGNOSTIC_PORTS = {
    "gait_state": 1,        # GaitState code as a float
    "alpha": 1,             # eq. 8
    "gamma": 1,             # eq. 18
    "tau_int_estimate": 5,  # Nm, [backpack, LH, LK, RH, RK]
    "tau_int_desired": 5,   # Nm, tau_int* after the 5 Hz filter
    "qdd_command": 5,       # rad/s^2, accelerations the controller pursues
    "fault": 1,             # Fault bit mask as a float
}
# The fused controllers also export, held in their state, the direct
# feedthrough of their last tick, [tau_int_estimate (5), fault (1)]: at
# t_k the values the two ports had at t_(k-1). A simulation's log reads it
# instead of evaluating the feedthrough at every tick (runs/log_drain.py).
HELD_FEEDTHROUGH_PORT = ("feedthrough_held", 6)


class GaitState(enum.IntEnum):
    """Fig. 2 gait states."""

    FLIGHT = 0
    LEFT_STANCE = 1
    RIGHT_STANCE = 2
    DOUBLE_STANCE = 3


class Fault(enum.IntFlag):
    """Fault bits reported on the ``fault`` port (and in exo_command)."""

    NONE = 0
    GRF_INVALID = 1         # NaN / negative / impossible GRF, clamped or held
    SENSOR_INVALID = 2      # NaN / inf or implausible joint or IMU readings, held
    QP_FAILED = 4           # QP infeasible or solver failure: safe command
    STATUS_STALE = 8        # watchdog: no valid status within the timeout
    STATUS_INVALID = 16     # malformed LCM status message
    DISABLED = 32           # enable / dead-man flag released: zero torque
    COMMAND_CLIPPED = 64    # a command had to be clipped to the limits
    STATUS_RESYNC = 128     # status sequence/clock jumped: held until the new
                            # stream is consistent for a few messages
    SPEED_LIMITED = 256     # a joint beyond the eq. 27 speed limit that the
                            # torque limits cannot bring back in one tick:
                            # it brakes as hard as eqs. 25-26 allow
    STATUS_SKIPPED = 512    # statuses came faster than the controller ticks:
                            # it answered the newest and skipped the others


def bit_counts(bits, flags: type[enum.IntFlag] = Fault, *,
               zeros: bool = False) -> dict[str, int]:
    """Ticks with each bit of the IntFlag ``flags`` set, by bit name in bit
    order (only the non-zero ones unless ``zeros``); a tick with two bits
    counts for both. ``bits``: a logged bit-mask column (floats or ints)."""
    b = np.asarray(bits, dtype=np.int64)
    out = {str(f.name): int(np.count_nonzero(b & int(f))) for f in flags if f}
    return out if zeros else {k: v for k, v in out.items() if v}


def format_fault_counts(counts: dict[str, int]) -> str:
    """``"QP_FAILED 6, COMMAND_CLIPPED 8"`` (the non-zero ones) or
    ``"none"``."""
    return ", ".join(f"{k} {v}" for k, v in counts.items() if v) or "none"
