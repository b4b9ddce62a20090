"""The project's X2 object dictionary, PDO, scale and sign table against the
facts of CORC (CANOpenRobotController at 1d8dc3c746d86cb284a5a7501d62a32d99d67609),
each asserted as a literal with its CORC line -- not against the simulated
nodes, which are built from the same table (docs/x2.md, "Facts carried
over")."""

from __future__ import annotations

import math

import numpy as np
import pytest
from canopen.objectdictionary import (INTEGER16, INTEGER32, UNSIGNED16,
                                      UNSIGNED32)

from exo_drake.hardware.x2 import cia402
from exo_drake.hardware.x2 import od
from exo_drake.hardware.x2.config import X2Config, load_x2_config
from exo_drake.hardware.x2.units import Units


@pytest.fixture(scope="module")
def cfg() -> X2Config:
    return load_x2_config()   # models/x2_can.yaml


def test_object_indices_are_corcs():
    # src/core/robot/Drive.h:258-271 OD_Addresses
    assert od.STATUSWORD == 0x6041
    assert od.CONTROLWORD == 0x6040
    assert od.POSITION_ACTUAL == 0x6064
    assert od.VELOCITY_ACTUAL == 0x606C
    assert od.TORQUE_ACTUAL == 0x6077
    assert od.TARGET_POSITION == 0x607A
    assert od.TARGET_VELOCITY == 0x60FF
    assert od.TARGET_TORQUE == 0x6071
    assert od.ERROR_CODE == 0x603F
    # src/hardware/drives/CopleyDrive.cpp:10 (input pin state for TPDO4)
    assert od.COPLEY_INPUT_PINS == 0x219A
    # src/core/robot/Drive.cpp:461 "write 0x6060 0 i8 4"
    assert od.MODE_OF_OPERATION == 0x6060


def test_sizes_are_corcs():
    # Drive.h:238-251 OD_DataSize (bytes) and :293-304 the C types
    t = od.entry_type
    assert t(0x6041) == UNSIGNED16 and t(0x6040) == UNSIGNED16
    assert t(0x6064) == INTEGER32 and t(0x606C) == INTEGER32
    assert t(0x6077) == INTEGER16 and t(0x6071) == INTEGER16
    assert t(0x607A) == INTEGER32 and t(0x60FF) == INTEGER32
    assert t(0x219A) == UNSIGNED32


def test_pdo_layouts_and_cob_ids_are_corcs():
    # Drive.h:195-199 TPDO_MappedObjects
    assert od.DRIVE_TPDOS == {1: ((0x6041, 0),), 2: ((0x6064, 0), (0x606C, 0)),
                              3: ((0x6077, 0),), 4: ((0x219A, 0),)}
    # Drive.h:205-209 RPDO_MappedObjects; CopleyDrive.cpp:12 RPDO1 = {CONTROL_WORD}
    assert od.DRIVE_RPDOS == {1: ((0x6040, 0),), 2: ((0x607A, 0),),
                              3: ((0x60FF, 0),), 4: ((0x6071, 0),)}
    # Drive.h:216-231 TPDO_COBID / RPDO_COBID (+ node ID)
    assert od.TPDO_BASE == (0x180, 0x280, 0x380, 0x480)
    assert od.RPDO_BASE == (0x200, 0x300, 0x400, 0x500)
    # Drive.cpp:189 TPDOs 0x01 (every SYNC), :199 RPDOs 0xff (on receipt)
    assert od.TPDO_EVERY_SYNC == 0x01 and od.RPDO_ON_RECEIPT == 0xFF
    # Drive.cpp:269 mapping entry = index * 0x10000 + sub * 0x100 + bits
    assert od.mapping_value(0x6064, 0, INTEGER32) == 0x60640020
    assert od.mapping_value(0x6077, 0, INTEGER16) == 0x60770010
    # FourierForceSensor.cpp:12-16: 0x180 + id, two 4-byte values
    assert [t for _, _, t in od.SENSOR_TPDO] == [INTEGER32, INTEGER32]
    assert od.struct_format([t for _, _, t in od.SENSOR_TPDO]) == "<ii"
    # FourierHandle.cpp:10-16: four 1-byte values
    assert od.struct_format([t for _, _, t in od.HANDLE_TPDO]) == "<BBBB"


def test_node_ids_and_buttons_are_corcs(cfg):
    # X2Robot.cpp:7-12 joint order, :611 CopleyDrive(id + 1)
    assert cfg.drives.node_ids == [1, 2, 3, 4]
    # X2Robot.cpp:641 FourierForceSensor(id + 17), :646 (id + 33), :659 handle 9
    assert cfg.gauges.node_ids == [17, 18, 19, 20]
    assert cfg.grf.node_ids == [33, 34]
    assert cfg.handle.node_id == 9
    # FourierHandle.h:21-26 RED 0 ... GREEN 3; X2Robot.cpp:832 red = e-stop;
    # X2DemoState.cpp:31 green = dead-man
    assert (cfg.handle.e_stop_button, cfg.handle.dead_man_button) == (0, 3)
    # core/application.h:69 NODEID 80
    assert cfg.master_node_id == 80
    # config/x2_params.yaml:27 network_id [141]
    assert cfg.imu.network_id == 141


def test_scales_are_corcs(cfg):
    # config/x2_params.yaml:12-13
    assert cfg.gauges.scale == [-0.324, -0.1326, 0.326, -0.137]
    assert cfg.grf.scale == [1.0, 1.0]
    # FourierForceSensor.cpp:8 calibrationOffset(1500); .h:15 calib_time 2.0
    assert cfg.gauges.initial_offset == 1500.0
    assert cfg.gauges.calibration_time == 2.0
    # X2Robot.cpp:17-31 hipJDP / kneeJDP
    assert cfg.drives.hip_pairs == [250880, 0, 90, 0]
    assert cfg.drives.knee_pairs == [0, 250880, 0, -90]
    # X2Joint.h:17-18
    assert (cfg.drives.motor_rated_torque, cfg.drives.reduction_ratio) == (
        0.319, 122.5)
    assert cfg.drives.torque_mode == 4   # Drive.cpp:461


def test_units_follow_corcs_formulas(cfg):
    u = Units(cfg)
    # X2Joint.cpp:19-29 with hipJDP: 250880 counts = 90 deg; kneeJDP:
    # 250880 counts = -90 deg (knee flexion negative, as the project's)
    np.testing.assert_allclose(u.decode_position([250880, 250880, 0, -250880]),
                               [math.pi / 2, -math.pi / 2, 0, math.pi / 2])
    # one joint revolution = 4 x 250880 = 1003520 counts (8192 x 122.5)
    assert 4 * 250880 == 8192 * 122.5
    # X2Joint.cpp:36: rad/s = units / (slope * 10)
    slope = 250880 / (math.pi / 2)
    np.testing.assert_allclose(u.decode_velocity([slope * 10, 0, 0, 0])[0], 1.0)
    # X2Joint.cpp:45-46: Nm = sign(slope) * units * 0.319 * 122.5 / 1000;
    # 1000 units = the rated torque at the joint = 39.0775 Nm
    np.testing.assert_allclose(u.decode_torque([1000, 1000, 0, 0]),
                               [39.0775, -39.0775, 0, 0])
    # FourierForceSensor.cpp:58-61: (raw - offset) * scale
    np.testing.assert_allclose(u.decode_gauges([1600, 1500, 1400, 1500],
                                               [1500] * 4),
                               [-32.4, 0, -32.6, 0])


def test_backpack_follows_corcs_formula(cfg):
    u = Units(cfg)
    # X2Robot.cpp:420-423: angle = -asin(R[2,2]) + pi/2; the identity
    # quaternion (R = I) reads 0 (CORC) = -pi/2 for the project (lying back)
    theta, rate = u.decode_backpack([0, 0, 0, 1], [0, 0, 0])
    assert theta == pytest.approx(-math.pi / 2)
    # the IMU turned by CORC's upright pi/2 about x reads upright (theta0 0)
    s = math.sin(math.pi / 4)
    theta, rate = u.decode_backpack([s, 0, 0, s], [0.5, 0, 0])
    assert theta == pytest.approx(0.0, abs=1e-12)
    # X2Robot.cpp:448-457: the gyro about that axis is the rate
    assert rate == pytest.approx(0.5)
    # round trip of the simulated IMU (float32: 1e-7 rad)
    buf = np.frombuffer(u.encode_backpack(0.2, -0.7), "<f4")
    theta, rate = u.decode_backpack(buf[:4], buf[4:])
    assert theta == pytest.approx(0.2, abs=1e-6)
    assert rate == pytest.approx(-0.7, abs=1e-6)


def test_controlwords_and_statuswords():
    # Drive.cpp:115-138 resetErrors 0x80, readyToSwitchOn 0x06, enable 0x0F
    assert (cia402.FAULT_RESET, cia402.SHUTDOWN, cia402.ENABLE_OPERATION,
            cia402.DISABLE_VOLTAGE) == (0x80, 0x06, 0x0F, 0x00)
    S = cia402.DriveState
    # CiA 402 statusword patterns
    assert cia402.drive_state(0x0250) == S.SWITCH_ON_DISABLED
    assert cia402.drive_state(0x0231) == S.READY_TO_SWITCH_ON
    assert cia402.drive_state(0x0237) == S.OPERATION_ENABLED
    assert cia402.drive_state(0x0218) == S.FAULT
    # CORC's sequence: 0x06 then 0x0F (X2Robot.cpp:237-254)
    s = cia402.transition(S.SWITCH_ON_DISABLED, 0x06, 0x00)
    assert s == S.READY_TO_SWITCH_ON
    assert cia402.transition(s, 0x0F, 0x06) == S.OPERATION_ENABLED
    # a fault is left only by a rising edge of bit 7
    assert cia402.transition(S.FAULT, 0x0F, 0x06) == S.FAULT
    assert cia402.transition(S.FAULT, 0x80, 0x0F) == S.SWITCH_ON_DISABLED
    assert cia402.transition(S.FAULT, 0x80, 0x80) == S.FAULT
    for st in S:
        assert cia402.drive_state(cia402.statusword(st)) == st
