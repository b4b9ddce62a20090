"""The bridge's network watch and enable ramp with fabricated cycles, and the
X2 config's one-line errors."""

from __future__ import annotations

import argparse

import pytest

from exo_drake.cli.resolve import x2_config
from exo_drake.cli.main import main
from exo_drake.hardware.x2.config import load_x2_config
from exo_drake.hardware.x2.monitor import (CAN_ERR_BUSOFF, Cycle, EnableRamp,
                                           NetworkMonitor, X2Fault)
from exo_drake.config.params import ParamError

H = 0.003
EXPECTED = {("drive", 0, 1): 1, ("drive", 1, 1): 2, ("gauge", 0): 17}


def _monitor():
    m = NetworkMonitor(expected=EXPECTED, heartbeat_ms={1: 20, 2: 20},
                       names={1: "left hip drive", 2: "left knee drive",
                              17: "left hip strain gauge"},
                       period=H, pdo_timeout_periods=3,
                       heartbeat_timeout_factor=2.5)
    m.start_heartbeats(0.0)
    return m


def _cycle(k, *, missing=(), late=(), hb=(1, 2), **kw):
    c = Cycle(k=k, time=k * H, **kw)
    c.on_time = {key for key in EXPECTED if key not in missing}
    c.late = set(late)
    if k % 7 == 0:   # a heartbeat every 21 ms
        c.heartbeats = {n: (k * H, 5) for n in hb}
    return c


def test_missing_pdo_is_late_twice_then_blocking_and_clears():
    m = _monitor()
    key = ("gauge", 0)
    bits = [m.update(_cycle(k, missing=[key] if 10 <= k < 15 else []))
            for k in range(20)]
    # cycles 10, 11: held (PDO_LATE); 12-14: PDO_MISSING (3 periods, the
    # gate's watchdog); 15: complete again, no fault
    assert [bool(b & X2Fault.PDO_LATE) for b in bits[10:15]] == [
        True, True, False, False, False]
    assert [bool(b & X2Fault.PDO_MISSING) for b in bits[9:16]] == [
        False, False, False, True, True, True, False]
    m.update(_cycle(13, missing=[key]))
    assert m.text.startswith("node 17 (left hip strain gauge): process data")
    assert m.node == 17


def test_lost_heartbeat_named_after_its_timeout():
    m = _monitor()
    lost_at = None
    for k in range(60):
        c = _cycle(k, hb=(1,) if k >= 14 else (1, 2))
        if m.update(c) & X2Fault.NODE_LOST and lost_at is None:
            lost_at = k
            assert m.text.startswith("node 2 (left knee drive): heartbeat lost")
    # last heartbeat of node 2 at k = 7 (21 ms); timeout 2.5 x 20 = 50 ms:
    # the first cycle after 71 ms is k = 24 (72 ms)
    assert lost_at == 24


def test_emcy_latched_until_acknowledged_after_its_reset():
    m = _monitor()
    m.update(_cycle(1, emcy=[(2, 0x2310, H)]))
    assert m.fault & X2Fault.EMCY and "0x2310" in m.text
    m.update(_cycle(2))
    assert m.fault & X2Fault.EMCY          # latched
    m.update(_cycle(3, emcy=[(2, 0x0000, 3 * H)]))
    assert 2 in m.drive_cleared and m.fault & X2Fault.EMCY
    assert m.acknowledge(True)
    assert not m.update(_cycle(4)) & X2Fault.EMCY


def test_bus_off_until_a_complete_cycle():
    m = _monitor()
    assert m.update(_cycle(1, error_frames=[CAN_ERR_BUSOFF])) & X2Fault.BUS_OFF
    assert m.update(_cycle(2, missing=list(EXPECTED))) & X2Fault.BUS_OFF
    assert not m.update(_cycle(3)) & X2Fault.BUS_OFF


def test_ramp_in_out_and_reset():
    r = EnableRamp(ramp_in=0.3, ramp_out=0.03, period=H)
    g = [r.step(pressed=True, blocked=False) for _ in range(100)]
    assert g[0] == pytest.approx(0.01) and g[-1] == 1.0 and g[98] < 1.0
    # released: 10 periods to zero; the dead-man counts as pressed until then
    out = [r.step(pressed=False, blocked=False) for _ in range(10)]
    assert out[0] == pytest.approx(0.9) and out[-1] == pytest.approx(0, abs=1e-12)
    r.step(pressed=True, blocked=False)
    assert r.step(pressed=True, blocked=True) == 0.0   # any block: at once


@pytest.mark.parametrize("text, field", [
    ("drives: {node_ids: [1, 2, 3]}", "drives.node_ids: must be a list of 4"),
    ("gauges: {scale: [0.3, 0.1, 0.3, 0.0]}", "gauges.scale[3]"),
    ("handle: {dead_man_button: 0}", "handle.dead_man_button: must differ"),
    ("bus: {hop_limit: 1}", "bus.hop_limit: must be 0"),
    ("grf: {node_ids: [17, 34]}", "node_ids: every node ID must be unique"),
    ("conventions: {backpack_sign: 2}", "conventions.backpack_sign"),
    ("safety: {ramp_in: -1}", "safety.ramp_in"),
    ("drives: {torque_mode: 1}", "drives.torque_mode"),
    ("drive: {node_ids: [1]}", "drive.node_ids: unknown field"),
])
def test_config_errors_name_the_field(text, field):
    with pytest.raises(ParamError) as e:
        load_x2_config(text=text)
    msg = str(e.value)
    assert "\n" not in msg and field in msg, msg


def test_can_flag_overrides_the_bus():
    args = argparse.Namespace(x2_config=None,
                              can="udp_multicast:239.74.1.2:40000")
    c = x2_config(args)
    assert (c.bus.interface, c.bus.channel, c.bus.port) == (
        "udp_multicast", "239.74.1.2", 40000)
    # models/x2_can.yaml puts the IMU on can1; a simulated network carries it
    assert load_x2_config().imu.channel == "can1" and c.imu.channel == ""
    robot = x2_config(argparse.Namespace(x2_config=None, can="socketcan:can2"))
    assert robot.bus.channel == "can2" and robot.imu.channel == "can1"
    for bad in ("can0", "tcp:x", "udp_multicast:239.74.1.2:port"):
        with pytest.raises(ParamError, match="--can"):
            x2_config(argparse.Namespace(x2_config=None, can=bad))


@pytest.mark.parametrize("argv, flag", [
    (["x2-bridge", "--robot-channel", "A B"], "--robot-channel"),
    (["x2-bridge", "--robot-channel", "EXO_STATUS"], "--robot-channel"),
    (["x2-bridge", "--duration", "-1"], "--duration"),
    (["x2-bridge", "--can", "can0"], "--can"),
    (["x2-bridge", "--x2-config", "/nonexistent/x2.yaml"], "x2.yaml"),
    (["sim-x2-can", "--can", "socketcan:can0"], "--can"),
    (["sim-x2-can", "--fault", "smoke:3@1"], "smoke"),
])
def test_x2_command_flags_fail_in_one_line(argv, flag):
    with pytest.raises(SystemExit) as e:
        main(argv)
    msg = str(e.value)
    assert flag in msg and "\n" not in msg, msg
