"""LCM types: the committed Python is what lcm-gen makes of lcmtypes/*.lcm."""

from __future__ import annotations

import struct

import pytest

from exo_drake.hardware import regen_lcmtypes
from exo_drake.hardware.lcmtypes import exo_command, exo_status


def test_regenerating_reproduces_committed_files(tmp_path):
    if regen_lcmtypes.find_lcm_gen() is None:
        pytest.skip("lcm-gen not found (install the `lcm` pip package)")
    if not all((regen_lcmtypes.LCM_SOURCE_DIR / f).is_file()
               for f in regen_lcmtypes.LCM_FILES):
        pytest.skip("lcmtypes/*.lcm sources not present (not a source tree)")
    written = regen_lcmtypes.regen(tmp_path)
    names = sorted(p.name for p in written)
    # lcm-gen writes one module per struct plus the package __init__.py.
    assert names == ["__init__.py", "exo_command.py", "exo_status.py"]
    committed = regen_lcmtypes.COMMITTED_DIR / regen_lcmtypes.PACKAGE
    for p in written:
        assert p.read_bytes() == (committed / p.name).read_bytes(), (
            f"{p.name} differs from the committed file: run "
            "`python -m exo_drake.hardware.regen_lcmtypes` (lcm-gen version?)")


def _status() -> exo_status:
    m = exo_status()
    m.utime, m.sequence, m.num_joints = 1_234_567, 42, 4
    m.joint_position = [0.1, -0.2, 0.3, -0.4]
    m.joint_velocity = [1.0, 2.0, 3.0, 4.0]
    m.joint_torque = [5.0, 6.0, 7.0, 8.0]
    m.backpack_pitch, m.backpack_rate = 0.05, -0.01
    m.grf_left, m.grf_right = [10.0, 300.0], [-5.0, 200.0]
    m.has_horizontal_grf, m.enable = False, True
    m.session, m.tag = 2 ** 62 + 3, bytes(range(32))
    return m


def test_status_round_trip_and_size():
    m = _status()
    data = m.encode()
    # 8 fingerprint + 8 utime + 4 sequence + 1 num_joints + 3*4*8 joint
    # arrays + 2*8 IMU + 2*2*8 GRF + 2 booleans + 8 session + 32 tag = 205
    # bytes, the tag last (hardware/auth.py signs all bytes before it).
    assert len(data) == 8 + 8 + 4 + 1 + 96 + 16 + 32 + 2 + 8 + 32
    assert data[-32:] == bytes(range(32))
    d = exo_status.decode(data)
    assert d.session == 2 ** 62 + 3 and d.tag == bytes(range(32))
    assert (d.utime, d.sequence, d.num_joints) == (1_234_567, 42, 4)
    assert list(d.joint_position) == [0.1, -0.2, 0.3, -0.4]
    assert list(d.joint_torque) == [5.0, 6.0, 7.0, 8.0]
    assert list(d.grf_right) == [-5.0, 200.0]
    assert d.has_horizontal_grf is False and d.enable is True


def test_command_round_trip_and_type_mismatch():
    c = exo_command()
    c.utime, c.status_sequence, c.num_joints = 9, 41, 4
    c.motor_torque = [80.0, -80.0, 0.5, 0.0]
    c.enable, c.controller_mode, c.fault_bits = True, 1, 64
    c.session, c.sequence, c.robot_session = 7, 2 ** 40, 2 ** 62 + 3
    c.tag = b"\xff" * 32
    data = c.encode()
    # 8 + 8 utime + 4 + 1 + 4*8 torques + 2 int8 + 4 fault_bits + 3*8
    # session fields + 32 tag = 115 bytes, the tag last
    assert len(data) == 115 and data[-32:] == b"\xff" * 32
    d = exo_command.decode(data)
    assert list(d.motor_torque) == [80.0, -80.0, 0.5, 0.0]
    assert (d.status_sequence, d.controller_mode, d.fault_bits) == (41, 1, 64)
    assert (d.session, d.sequence, d.robot_session) == (7, 2 ** 40,
                                                        2 ** 62 + 3)
    # The fingerprints differ, so a command on the status channel is
    # refused by decode (serializer.decode_message turns this into an
    # UndecodableMessage, which the loops ignore).
    with pytest.raises(ValueError):
        exo_status.decode(c.encode())
    with pytest.raises((ValueError, struct.error)):
        exo_status.decode(_status().encode()[:50])  # truncated
