"""The X2's object dictionaries and PDO layouts, as CORC uses them.

One table serves both ends: the bridge's master (python-canopen
``RemoteNode``) and the simulated network's nodes (``LocalNode``) are built
from :func:`drive_od`, :func:`sensor_od` and :func:`handle_od`. The values
are facts read in CORC (CANOpenRobotController, the commit and lines in
docs/x2.md, "Facts carried over"); ``tests/test_x2_od.py`` asserts them as
literals with their citations, not against the simulated nodes.

Drives (Copley, CiA 402): TPDO1 statusword, TPDO2 position + velocity
actual, TPDO3 torque actual, TPDO4 Copley's input pin state, each sent on
every SYNC (transmission type 1); RPDO1 controlword, RPDO2 target position,
RPDO3 target velocity, RPDO4 target torque, applied on receipt (type 0xFF).
The strain-gauge and ground-reaction boards send one TPDO on COB-ID
0x180 + node ID with two INTEGER32 (the first is the reading); the handle
one with four UNSIGNED8 (red, blue, yellow, green; 1 = pressed). CORC
configures no PDO on those boards (it only listens), so their objects here
(0x2000) are the simulation's own: the bridge never reads them.
"""

from __future__ import annotations

import dataclasses as dc

from canopen import objectdictionary as cod
from canopen.objectdictionary import (INTEGER8, INTEGER16, INTEGER32,
                                      UNSIGNED8, UNSIGNED16, UNSIGNED32)

# CiA 301 / 402 object indices used by CORC (Drive.h OD_Addresses)
STATUSWORD = 0x6041
CONTROLWORD = 0x6040
MODE_OF_OPERATION = 0x6060
MODE_DISPLAY = 0x6061
POSITION_ACTUAL = 0x6064
VELOCITY_ACTUAL = 0x606C
TORQUE_ACTUAL = 0x6077
TARGET_TORQUE = 0x6071
TARGET_POSITION = 0x607A
TARGET_VELOCITY = 0x60FF
MOTOR_RATED_TORQUE = 0x6076
ERROR_CODE = 0x603F
COPLEY_INPUT_PINS = 0x219A     # CopleyDrive: "INPUT PIN STATE" for TPDO4
HEARTBEAT_PRODUCER = 0x1017
HEARTBEAT_CONSUMER = 0x1016
CYCLE_PERIOD = 0x1006
RPDO_COMM, RPDO_MAP = 0x1400, 0x1600
TPDO_COMM, TPDO_MAP = 0x1800, 0x1A00
SENSOR_RAW = 0x2000            # the simulated boards' own (see module doc)

SYNC_COB = 0x80
TIME_COB = 0x100
EMCY_BASE = 0x80
HEARTBEAT_BASE = 0x700
TPDO_BASE = (0x180, 0x280, 0x380, 0x480)   # + node ID, TPDO1..4
RPDO_BASE = (0x200, 0x300, 0x400, 0x500)   # + node ID, RPDO1..4
TPDO_EVERY_SYNC = 0x01
RPDO_ON_RECEIPT = 0xFF

_TYPES = {INTEGER8: "i8", INTEGER16: "i16", INTEGER32: "i32",
          UNSIGNED8: "u8", UNSIGNED16: "u16", UNSIGNED32: "u32"}
_SIZE = {INTEGER8: 1, INTEGER16: 2, INTEGER32: 4, UNSIGNED8: 1,
         UNSIGNED16: 2, UNSIGNED32: 4}
_STRUCT = {INTEGER8: "b", INTEGER16: "h", INTEGER32: "i", UNSIGNED8: "B",
           UNSIGNED16: "H", UNSIGNED32: "I"}


@dc.dataclass(frozen=True)
class Entry:
    index: int
    subindex: int
    name: str
    data_type: int
    access: str = "rw"


# The drive's process data (CORC Drive.h: OD_Addresses, OD_DataSize)
DRIVE_ENTRIES = (
    Entry(STATUSWORD, 0, "statusword", UNSIGNED16, "ro"),
    Entry(ERROR_CODE, 0, "error_code", UNSIGNED16, "ro"),
    Entry(POSITION_ACTUAL, 0, "position_actual", INTEGER32, "ro"),
    Entry(VELOCITY_ACTUAL, 0, "velocity_actual", INTEGER32, "ro"),
    Entry(TORQUE_ACTUAL, 0, "torque_actual", INTEGER16, "ro"),
    Entry(CONTROLWORD, 0, "controlword", UNSIGNED16),
    Entry(TARGET_POSITION, 0, "target_position", INTEGER32),
    Entry(TARGET_VELOCITY, 0, "target_velocity", INTEGER32),
    Entry(TARGET_TORQUE, 0, "target_torque", INTEGER16),
    Entry(COPLEY_INPUT_PINS, 0, "input_pin_state", UNSIGNED32, "ro"),
    Entry(MODE_OF_OPERATION, 0, "mode_of_operation", INTEGER8),
    Entry(MODE_DISPLAY, 0, "mode_display", INTEGER8, "ro"),
    Entry(MOTOR_RATED_TORQUE, 0, "motor_rated_torque", UNSIGNED32, "ro"),
)

# PDO number -> mapped (index, subindex) (CORC Drive.h TPDO_MappedObjects /
# RPDO_MappedObjects; CopleyDrive.cpp: RPDO1 without the digital outputs)
DRIVE_TPDOS = {1: ((STATUSWORD, 0),),
               2: ((POSITION_ACTUAL, 0), (VELOCITY_ACTUAL, 0)),
               3: ((TORQUE_ACTUAL, 0),),
               4: ((COPLEY_INPUT_PINS, 0),)}
DRIVE_RPDOS = {1: ((CONTROLWORD, 0),),
               2: ((TARGET_POSITION, 0),),
               3: ((TARGET_VELOCITY, 0),),
               4: ((TARGET_TORQUE, 0),)}

# FourierForceSensor.cpp configureMasterPDOs: 2 x INTEGER32 on 0x180 + id;
# FourierHandle.cpp: 4 x 1 byte (INTEGER32 storage, 1 byte mapped)
SENSOR_TPDO = ((SENSOR_RAW, 1, INTEGER32), (SENSOR_RAW, 2, INTEGER32))
HANDLE_TPDO = tuple((SENSOR_RAW, i, UNSIGNED8) for i in (1, 2, 3, 4))


def struct_format(types) -> str:
    """Little-endian struct format of a PDO's mapped data types."""
    return "<" + "".join(_STRUCT[t] for t in types)


def entry_type(index: int, subindex: int = 0) -> int:
    for e in DRIVE_ENTRIES:
        if (e.index, e.subindex) == (index, subindex):
            return e.data_type
    raise KeyError(f"0x{index:04X}:{subindex} is not a drive entry")


def mapping_value(index: int, subindex: int, data_type: int) -> int:
    """The 32-bit PDO mapping entry (index << 16 | subindex << 8 | bits),
    as CORC writes it (Drive.cpp generateTPDOConfigSDO)."""
    return (index << 16) | (subindex << 8) | (8 * _SIZE[data_type])


def _var(name, index, sub, data_type, access="rw", default=0):
    v = cod.ODVariable(name, index, sub)
    v.data_type = data_type
    v.access_type = access
    v.default = default
    return v


def _add_var(od, e: Entry, default=0) -> None:
    od.add_object(_var(e.name, e.index, e.subindex, e.data_type, e.access,
                       default))


def _add_pdo_records(od, node_id: int, n: int) -> None:
    for kind, comm, mapping, base in (("rpdo", RPDO_COMM, RPDO_MAP, RPDO_BASE),
                                      ("tpdo", TPDO_COMM, TPDO_MAP, TPDO_BASE)):
        for i in range(n):
            rec = cod.ODRecord(f"{kind}{i + 1}_communication", comm + i)
            rec.add_member(_var("highest_subindex", comm + i, 0, UNSIGNED8,
                                "ro", 5))
            rec.add_member(_var("cob_id", comm + i, 1, UNSIGNED32, "rw",
                                (base[i] + node_id) | 0x80000000))
            rec.add_member(_var("transmission_type", comm + i, 2, UNSIGNED8,
                                "rw", 0xFF))
            rec.add_member(_var("inhibit_time", comm + i, 3, UNSIGNED16))
            rec.add_member(_var("event_timer", comm + i, 5, UNSIGNED16))
            od.add_object(rec)
            arr = cod.ODRecord(f"{kind}{i + 1}_mapping", mapping + i)
            arr.add_member(_var("number_of_entries", mapping + i, 0, UNSIGNED8))
            for s in range(1, 9):
                arr.add_member(_var(f"entry_{s}", mapping + i, s, UNSIGNED32))
            od.add_object(arr)


def _add_communication(od) -> None:
    od.add_object(_var("device_type", 0x1000, 0, UNSIGNED32, "ro"))
    od.add_object(_var("error_register", 0x1001, 0, UNSIGNED8, "ro"))
    od.add_object(_var("communication_cycle_period", CYCLE_PERIOD, 0,
                       UNSIGNED32))
    od.add_object(_var("producer_heartbeat_time", HEARTBEAT_PRODUCER, 0,
                       UNSIGNED16))


def drive_od(node_id: int, motor_rated_torque_mnm: int = 319
             ) -> cod.ObjectDictionary:
    """A Copley drive's dictionary: communication objects, the four RPDO
    and TPDO records, CORC's CiA 402 entries (module doc)."""
    od = cod.ObjectDictionary()
    od.node_id = node_id
    _add_communication(od)
    _add_pdo_records(od, node_id, 4)
    for e in DRIVE_ENTRIES:
        _add_var(od, e, motor_rated_torque_mnm
                 if e.index == MOTOR_RATED_TORQUE else 0)
    return od


def sensor_od(node_id: int, tpdo=SENSOR_TPDO) -> cod.ObjectDictionary:
    """A strain-gauge / ground-reaction board (or, with ``HANDLE_TPDO``, the
    handle): TPDO1 on 0x180 + node ID with CORC's layout (module doc)."""
    od = cod.ObjectDictionary()
    od.node_id = node_id
    _add_communication(od)
    _add_pdo_records(od, node_id, 1)
    rec = cod.ODRecord("readings", SENSOR_RAW)
    rec.add_member(_var("count", SENSOR_RAW, 0, UNSIGNED8, "ro", len(tpdo)))
    for idx, sub, t in tpdo:
        rec.add_member(_var(f"reading_{sub}", idx, sub, t, "ro"))
    od.add_object(rec)
    return od


def handle_od(node_id: int) -> cod.ObjectDictionary:
    return sensor_od(node_id, HANDLE_TPDO)


def type_name(data_type: int) -> str:
    return _TYPES[data_type]
