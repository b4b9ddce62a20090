"""Friction identification from a user's LCM log (analysis/friction_log.py)
and `exo-drake experiment friction --from-log`.

The log is written the way ``lcm-logger`` records the bus of ``exo-drake
hardware``: real lcm-gen messages in an ``lcm.EventLog``, status j carrying
the simulated rig's angles and rates, the command answering status j−1
carrying the chirp torque acting at sample j (module doc of friction_log).
"""

import json

import lcm
import numpy as np
import pytest

from exo_drake.analysis.friction_id import identify_friction, save_friction_csv
from exo_drake.analysis.friction_log import (FrictionLogError,
                                             friction_data_from_events,
                                             load_friction_log)
from exo_drake.cli import main
from exo_drake.hardware.lcm_log import LogEvent
from exo_drake.hardware.lcmtypes import exo_command, exo_status
from exo_drake.params import JOINT_NAMES

@pytest.fixture(scope="module")
def rig(friction_rig):
    return friction_rig["left"]


def _status(seq, utime, q, v, theta0):
    m = exo_status()
    m.utime, m.sequence, m.num_joints = int(utime), int(seq), 4
    m.joint_position, m.joint_velocity = list(q), list(v)
    m.joint_torque = [0.0] * 4
    m.backpack_pitch, m.backpack_rate = float(theta0), 0.0
    m.grf_left, m.grf_right = [0.0, 0.0], [0.0, 0.0]
    m.has_horizontal_grf, m.enable = False, True
    return m.encode()


def _command(utime, answers, tau, enable=True):
    m = exo_command()
    m.utime, m.status_sequence, m.num_joints = int(utime), int(answers), 4
    m.motor_torque = list(tau)
    m.enable, m.controller_mode, m.fault_bits = enable, 0, 0
    return m.encode()


def _events(data, *, start_seq=100, skip=()):
    """Status j and, 1 ms later, the command answering it, which carries the
    torque of sample j+1. Statuses in ``skip`` are not recorded."""
    ev = []
    n = len(data.t)
    for j in range(n):
        u = int(round(data.t[j] * 1e6)) + 1_000_000
        if j not in skip:
            ev.append(LogEvent(u, "EXO_STATUS", _status(
                start_seq + j, u, data.q[j], data.v[j], data.theta0[j])))
        if j + 1 < n:
            ev.append(LogEvent(u + 1000, "EXO_COMMAND", _command(
                u + 1000, start_seq + j, data.tau_motor[j + 1])))
    return ev


def _write_log(path, events):
    log = lcm.EventLog(str(path), "w", overwrite=True)
    for e in events:
        log.write_event(e.timestamp, e.channel, e.data)
    log.close()
    return path


def test_pairing_reproduces_the_recording_exactly(rig):
    # Segment 0 of the rig (one chirp): every sample but the first (its
    # previous status has no answer) comes back exactly.
    seg = rig.segment == 0
    one = type(rig)(rig.t[seg], rig.q[seg], rig.tau_motor[seg], rig.v[seg],
                    rig.theta0[seg])
    data, summary = friction_data_from_events(_events(one))
    assert summary.statuses == len(one.t) and summary.unanswered == 1
    assert summary.segments == 1 and summary.rejected == 0
    np.testing.assert_allclose(data.t, one.t[1:] + 1.0, atol=1e-6)
    np.testing.assert_array_equal(data.q, one.q[1:])
    np.testing.assert_array_equal(data.v, one.v[1:])
    np.testing.assert_array_equal(data.tau_motor, one.tau_motor[1:])


def test_lcm_log_recovers_the_simulated_coefficients(params, rig, tmp_path):
    # Both chirps in one log: the rig's second chirp starts its own sequence
    # numbers after a gap, so the reader splits it into a second segment.
    events = []
    for k in range(2):
        seg = rig.segment == k
        part = type(rig)(rig.t[seg] + 100.0 * k, rig.q[seg],
                         rig.tau_motor[seg], rig.v[seg], rig.theta0[seg])
        events += _events(part, start_seq=100 + 100_000 * k)
    path = _write_log(tmp_path / "friction.lcmlog", events)
    data, summary = load_friction_log(path)
    assert summary.segments == 2 and summary.unanswered == 2
    res = identify_friction(data, params)
    for name in ("left_hip", "left_knee"):
        k = JOINT_NAMES.index(name)
        fit = res.fits[name]
        # Issue 5: within 10 % and R² > 0.9 (as from the simulated rig).
        assert fit.c0 == pytest.approx(params.drive.coulomb[k], rel=0.10), name
        assert fit.c1 == pytest.approx(params.drive.viscous[k], rel=0.10), name
        assert fit.r2 > 0.9, name


def test_gaps_and_bad_messages_split_segments(rig):
    seg = rig.segment == 0
    one = type(rig)(rig.t[seg][:200], rig.q[seg][:200],
                    rig.tau_motor[seg][:200], rig.v[seg][:200],
                    rig.theta0[seg][:200])
    events = _events(one, skip={80})
    bad = _status(10_000, 5, [np.nan] * 4, [0.0] * 4, 0.0)
    events.insert(10, LogEvent(5, "EXO_STATUS", bad))
    events.insert(20, LogEvent(6, "EXO_COMMAND", b"\x00" * 12))
    data, summary = friction_data_from_events(events)
    assert summary.rejected == 2 and "NaN" in summary.first_error
    # Status 80 missing: sample 81's previous status has no answer... it
    # does (the command answering 80 was recorded), but 80 -> 81 skips a
    # sequence number, so a new segment starts there.
    assert summary.segments == 2
    assert len(data.t) == 200 - 1 - 1
    # A disabled command means zero torque.
    ev2 = _events(one)
    i = next(k for k, e in enumerate(ev2) if e.channel == "EXO_COMMAND")
    ev2[i] = LogEvent(ev2[i].timestamp, "EXO_COMMAND",
                      _command(ev2[i].timestamp, 100, [9.0] * 4, enable=False))
    d2, _ = friction_data_from_events(ev2)
    np.testing.assert_array_equal(d2.tau_motor[0], 0.0)


def test_unusable_logs_say_why(tmp_path, rig):
    with pytest.raises(FrictionLogError, match="no usable EXO_COMMAND"):
        friction_data_from_events([e for e in _events(rig)
                                   if e.channel == "EXO_STATUS"][:50])
    with pytest.raises(FrictionLogError, match="no usable EXO_STATUS"):
        friction_data_from_events([])
    junk = tmp_path / "junk.lcmlog"
    junk.write_bytes(b"not an lcm log at all")
    with pytest.raises(FrictionLogError):
        load_friction_log(junk)
    with pytest.raises(FileNotFoundError):
        load_friction_log(tmp_path / "missing.lcmlog")


def test_cli_identifies_from_a_users_log(params, rig, tmp_path, capsys):
    path = save_friction_csv(tmp_path / "mine.csv", rig)
    out = tmp_path / "out"
    code = main(["experiment", "friction", "--from-log", str(path),
                 "--out", str(out)])
    assert code == 0
    text = capsys.readouterr().out
    assert "Left hip" in text and "Left knee" in text
    res = json.loads((out / "results.json").read_text())
    fit = res["friction"]["joints"]["left_hip"]
    assert fit["c0"] == pytest.approx(params.drive.coulomb[0], rel=0.10)
    assert "c0_true" not in fit     # a user's recording has no truth
    assert (out / "report.md").is_file()


@pytest.mark.parametrize("argv, needle", [
    (["experiment", "transparency", "--from-log", "x.csv"], "--from-log"),
    (["experiment", "friction", "--from-log", "/nonexistent/x.lcmlog"],
     "no such file"),
    (["experiment", "friction", "--params", "x.yaml"], "only with --from-log"),
    (["experiment", "friction", "--from-log", "x.csv", "--params",
      "/nonexistent/exo.yaml"], "--params"),
])
def test_cli_from_log_errors_name_the_problem(tmp_path, capsys, argv, needle):
    code = main([*argv, "--out", str(tmp_path / "o")])
    assert code == 2
    assert needle in capsys.readouterr().err
