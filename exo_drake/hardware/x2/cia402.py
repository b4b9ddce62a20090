"""The CiA 402 drive state machine: statusword decoding, controlword
commands, and the drive's transitions (for the simulated drives).

The master (``x2-bridge``) brings each drive into torque mode the way CORC
does (``X2Robot::initTorqueControl``: mode of operation 4 by SDO, then
controlword 0x06 "shutdown" = ready to switch on, then 0x0F "enable
operation"; ``Drive::resetErrors`` writes 0x80), but checks the statusword
at each step instead of sleeping 2 ms, and back out (0x06, then 0x00).
The statusword patterns are CiA 402's (the drive's state machine, Copley
CANopen Programmer's Manual).
"""

from __future__ import annotations

import enum


class DriveState(enum.IntEnum):
    NOT_READY = 0
    SWITCH_ON_DISABLED = 1
    READY_TO_SWITCH_ON = 2
    SWITCHED_ON = 3
    OPERATION_ENABLED = 4
    QUICK_STOP_ACTIVE = 5
    FAULT_REACTION_ACTIVE = 6
    FAULT = 7


# controlword commands (CORC Drive.cpp resetErrors / readyToSwitchOn /
# enable / disable)
FAULT_RESET = 0x80
SHUTDOWN = 0x06
SWITCH_ON = 0x07
ENABLE_OPERATION = 0x0F
DISABLE_VOLTAGE = 0x00

# (mask, value, state), CiA 402 statusword table
_PATTERNS = ((0x4F, 0x00, DriveState.NOT_READY),
             (0x4F, 0x40, DriveState.SWITCH_ON_DISABLED),
             (0x6F, 0x21, DriveState.READY_TO_SWITCH_ON),
             (0x6F, 0x23, DriveState.SWITCHED_ON),
             (0x6F, 0x27, DriveState.OPERATION_ENABLED),
             (0x6F, 0x07, DriveState.QUICK_STOP_ACTIVE),
             (0x4F, 0x0F, DriveState.FAULT_REACTION_ACTIVE),
             (0x4F, 0x08, DriveState.FAULT))
_STATUSWORD = {s: v for _, v, s in _PATTERNS}
FAULT_BIT = 0x08


def drive_state(statusword: int) -> DriveState:
    """The state a statusword reports (NOT_READY if it matches none)."""
    for mask, value, state in _PATTERNS:
        if statusword & mask == value:
            return state
    return DriveState.NOT_READY


def statusword(state: DriveState) -> int:
    """The statusword a drive in ``state`` reports (bit 9 "remote" set)."""
    return _STATUSWORD[state] | 0x0200


def transition(state: DriveState, controlword: int,
               previous_controlword: int) -> DriveState:
    """The drive's next state after a new controlword (CiA 402 device
    control: the command is decoded from bits 0-3 and 7)."""
    if state in (DriveState.FAULT, DriveState.FAULT_REACTION_ACTIVE):
        rising = controlword & FAULT_RESET and not previous_controlword & FAULT_RESET
        return DriveState.SWITCH_ON_DISABLED if rising else DriveState.FAULT
    if controlword & FAULT_RESET:
        return state
    if not controlword & 0x02:                      # disable voltage
        return DriveState.SWITCH_ON_DISABLED
    if not controlword & 0x04:                      # quick stop
        return (DriveState.SWITCH_ON_DISABLED
                if state != DriveState.OPERATION_ENABLED
                else DriveState.QUICK_STOP_ACTIVE)
    cmd = controlword & 0x0F
    if cmd & 0x07 == SHUTDOWN:
        return (DriveState.READY_TO_SWITCH_ON
                if state != DriveState.QUICK_STOP_ACTIVE
                else DriveState.SWITCH_ON_DISABLED)
    if cmd == SWITCH_ON:
        if state in (DriveState.READY_TO_SWITCH_ON,
                     DriveState.OPERATION_ENABLED, DriveState.SWITCHED_ON):
            return DriveState.SWITCHED_ON
        return state
    if cmd == ENABLE_OPERATION:
        if state in (DriveState.READY_TO_SWITCH_ON, DriveState.SWITCHED_ON,
                     DriveState.OPERATION_ENABLED,
                     DriveState.QUICK_STOP_ACTIVE):
            return DriveState.OPERATION_ENABLED
        return state
    return state
