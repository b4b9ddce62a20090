"""The bridge's watch over the CAN network, and its enable ramp.

:class:`NetworkMonitor` turns one SYNC cycle's arrivals (process data,
heartbeats, EMCY, error frames) into :class:`X2Fault` bits (``NODE_LOST``,
``NODE_STATE``, ``EMCY``, ``DRIVE_FAULT``, ``PDO_LATE``, ``PDO_MISSING``,
``BUS_OFF``) and a sentence naming the node; :class:`EnableRamp` blends the
gate's torque in and out. A blocking fault zeroes the torque at once and
resets the ramp. Plain Python, no I/O. Each fault's rule: docs/x2.md, "Faults".
"""

from __future__ import annotations

import dataclasses as dc
import enum

CAN_ERR_BUSOFF = 0x40        # SocketCAN error class (linux/can/error.h)
CAN_ERR_RESTARTED = 0x100
NMT_OPERATIONAL = 0x05
NMT_STATES = {0x00: "boot-up", 0x04: "stopped", 0x05: "operational",
              0x7F: "pre-operational"}


class X2Fault(enum.IntFlag):
    """The bridge's own fault bits (the robot-side channel's
    ``bridge_fault``; the gate's are ``RobotFault``)."""

    NONE = 0
    NODE_LOST = 1
    NODE_STATE = 2
    EMCY = 4
    DRIVE_FAULT = 8
    PDO_LATE = 16
    PDO_MISSING = 32
    BUS_OFF = 64
    RAMPING = 128        # the ramp is between 0 and 1 (not blocking)
    STARTING = 256       # the drives are being enabled


BLOCKING = (X2Fault.NODE_LOST | X2Fault.NODE_STATE | X2Fault.EMCY
            | X2Fault.DRIVE_FAULT | X2Fault.PDO_MISSING | X2Fault.BUS_OFF
            | X2Fault.STARTING)


@dc.dataclass
class Cycle:
    """What the bridge saw in one SYNC cycle (filled by the master)."""

    k: int
    time: float                                   # s, the cycle's clock
    on_time: set = dc.field(default_factory=set)  # PDO keys before the deadline
    late: set = dc.field(default_factory=set)     # PDO keys after it
    heartbeats: dict = dc.field(default_factory=dict)   # node -> (time, state)
    emcy: list = dc.field(default_factory=list)         # (node, code, time)
    error_frames: list = dc.field(default_factory=list)  # can_id of each
    send_failed: str = ""


class NetworkMonitor:
    """Fault bits from the cycles (module doc). ``expected``: PDO key ->
    node ID, every key expected once per cycle; ``heartbeat_ms``: node ->
    producer time (0 or absent: not watched); ``names``: node -> name."""

    def __init__(self, *, expected: dict, heartbeat_ms: dict, names: dict,
                 period: float, pdo_timeout_periods: int,
                 heartbeat_timeout_factor: float) -> None:
        self.expected = dict(expected)
        self.nodes = sorted(set(expected.values()))
        self.hb_timeout = {n: heartbeat_timeout_factor * ms * 1e-3
                           for n, ms in heartbeat_ms.items() if ms > 0}
        self.names = names
        self.period = period
        self.pdo_timeout = int(pdo_timeout_periods)
        self.missing_since: dict[int, int] = {}   # node -> first missing cycle
        self.last_hb: dict[int, float] = {}
        self.hb_state: dict[int, int] = {}
        self.hb_start: float | None = None
        self.latched = X2Fault.NONE
        self.latched_text = ""
        self.latched_node = 0
        self.drive_cleared: set = set()
        self.bus_off = False
        self.fault = X2Fault.NONE
        self.text = ""
        self.node = 0

    def name(self, node: int) -> str:
        return f"node {node} ({self.names.get(node, 'unknown')})"

    def start_heartbeats(self, t: float) -> None:
        """Start the heartbeat clocks (after the nodes were configured)."""
        self.hb_start = t

    def update(self, c: Cycle, *, drives_enabled: dict | None = None
               ) -> X2Fault:
        """The fault bits after cycle ``c``; ``drives_enabled``: drive node
        -> whether its statusword says operation enabled (only drives the
        bridge holds enabled)."""
        fault, texts, nodes = X2Fault.NONE, [], []

        def add(bit, node, text):
            nonlocal fault
            fault |= bit
            texts.append(f"{self.name(node)}: {text}" if node else text)
            nodes.append(node)

        for can_id in c.error_frames:
            if can_id & CAN_ERR_BUSOFF:
                self.bus_off = True
        if c.send_failed:
            self.bus_off = True
        complete = all(key in c.on_time for key in self.expected)
        if self.bus_off and complete and not c.error_frames:
            self.bus_off = False
        if self.bus_off:
            add(X2Fault.BUS_OFF, 0, "CAN bus-off" + (
                f" ({c.send_failed})" if c.send_failed else ""))
        # process data
        missing_nodes = sorted({n for key, n in self.expected.items()
                                if key not in c.on_time})
        for n in list(self.missing_since):
            if n not in missing_nodes:
                del self.missing_since[n]
        for n in missing_nodes:
            first = self.missing_since.setdefault(n, c.k)
            cycles = c.k - first + 1
            late = any(key in c.late for key, m in self.expected.items()
                       if m == n)
            if cycles >= self.pdo_timeout:
                add(X2Fault.PDO_MISSING, n, f"process data missing for "
                    f"{cycles} cycles" + (" (arriving late)" if late else ""))
            else:
                add(X2Fault.PDO_LATE, n, "process data late" if late
                    else "process data missing this cycle")
        # heartbeats
        for n, (t, state) in c.heartbeats.items():
            self.last_hb[n] = t
            self.hb_state[n] = state
        if self.hb_start is not None:
            for n, timeout in self.hb_timeout.items():
                last = self.last_hb.get(n, self.hb_start)
                if c.time - last > timeout:
                    add(X2Fault.NODE_LOST, n, f"heartbeat lost (none for "
                        f"{1e3 * (c.time - last):.0f} ms, timeout "
                        f"{1e3 * timeout:.0f} ms)")
                elif n in self.hb_state and self.hb_state[n] != NMT_OPERATIONAL:
                    s = self.hb_state[n]
                    add(X2Fault.NODE_STATE, n, "heartbeat reports "
                        f"{NMT_STATES.get(s, hex(s))}, not operational")
        # emergencies and drive faults: latched
        for node, code, _ in c.emcy:
            if code == 0:
                self.drive_cleared.add(node)
            else:
                self.drive_cleared.discard(node)
                self._latch(X2Fault.EMCY, node,
                            f"EMCY error code 0x{code:04X}")
        for node, ok in (drives_enabled or {}).items():
            if not ok and not self.latched & X2Fault.DRIVE_FAULT:
                self._latch(X2Fault.DRIVE_FAULT, node,
                            "drive left operation enabled")
        if self.latched:
            fault |= self.latched
            texts.insert(0, self.latched_text)
            nodes.insert(0, self.latched_node)
        self.fault = fault
        self.text = "; ".join(texts)
        self.node = nodes[0] if nodes else 0
        return fault

    def _latch(self, bit, node, text) -> None:
        if not self.latched:
            self.latched_text = f"{self.name(node)}: {text}"
            self.latched_node = node
        self.latched |= bit

    def acknowledge(self, drives_ok: bool) -> bool:
        """The operator's acknowledgement (dead-man released and pressed):
        clears the latched drive faults when the drives report no fault.
        Returns whether the drives must be re-enabled."""
        if self.latched and drives_ok:
            self.latched = X2Fault.NONE
            self.latched_text = ""
            self.latched_node = 0
            return True
        return False


class EnableRamp:
    """Torque gain r in [0, 1]: 0 at once while anything blocks; up at
    1/ramp_in per second while the dead-man is pressed, down at
    1/ramp_out while it is released (0 s = at once). While r > 0 after a
    release the dead-man counts as pressed for the gate and the status, so
    the controller keeps computing the torque that fades out."""

    def __init__(self, *, ramp_in: float, ramp_out: float, period: float
                 ) -> None:
        self.up = 1.0 if ramp_in <= 0 else period / ramp_in
        self.down = 1.0 if ramp_out <= 0 else period / ramp_out
        self.gain = 0.0

    def effective_dead_man(self, pressed: bool) -> bool:
        return pressed or self.gain > 0.0

    def step(self, *, pressed: bool, blocked: bool) -> float:
        if blocked:
            self.gain = 0.0
        elif pressed:
            self.gain = min(1.0, self.gain + self.up)
        else:
            self.gain = max(0.0, self.gain - self.down)
        return self.gain
