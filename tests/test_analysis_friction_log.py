"""Friction identification from a user's LCM log (experiments/friction/log.py)
and `exo-drake experiment friction --from-log`.

The log is written the way ``lcm-logger`` records the bus of ``exo-drake
hardware``: real lcm-gen messages in an ``lcm.EventLog``, status j carrying
the simulated rig's angles and rates, the command answering status j−1
carrying the chirp torque acting at sample j (module doc of experiments/friction/log.py).
"""

import json

import lcm
import numpy as np
import pytest

from exo_drake.experiments.friction.checks import FrictionCheckError
from exo_drake.experiments.friction.identification import (FrictionData,
                                                           identify_friction)
from exo_drake.experiments.friction.csv_log import (load_friction_csv,
                                                    save_friction_csv)
from exo_drake.experiments.friction.log import (FrictionLogError,
                                                friction_data_from_events,
                                                load_friction_log)
from exo_drake.cli.main import main
from exo_drake.hardware.lcm_log import LogEvent
from exo_drake.hardware.lcmtypes import exo_command, exo_status
from exo_drake.config.params import JOINT_NAMES

@pytest.fixture(scope="module")
def rig(friction_rig):
    return friction_rig["left"]


def _status(seq, utime, q, v, theta0, fz=0.0):
    m = exo_status()
    m.utime, m.sequence, m.num_joints = int(utime), int(seq), 4
    m.joint_position, m.joint_velocity = list(q), list(v)
    m.joint_torque = [0.0] * 4
    m.backpack_pitch, m.backpack_rate = float(theta0), 0.0
    m.grf_left, m.grf_right = [0.0, fz], [0.0, fz]
    m.has_horizontal_grf, m.enable = False, True
    return m.encode()


def _command(utime, answers, tau, enable=True):
    m = exo_command()
    m.utime, m.status_sequence, m.num_joints = int(utime), int(answers), 4
    m.motor_torque = list(tau)
    m.enable, m.controller_mode, m.fault_bits = enable, 0, 0
    return m.encode()


def _events(data, *, start_seq=100, skip=(), fz=0.0):
    """Status j and, 1 ms later, the command answering it, which carries the
    torque of sample j+1. Statuses in ``skip`` are not recorded; ``fz``:
    the vertical force on each foot."""
    ev = []
    n = len(data.t)
    for j in range(n):
        u = int(round(data.t[j] * 1e6)) + 1_000_000
        if j not in skip:
            ev.append(LogEvent(u, "EXO_STATUS", _status(
                start_seq + j, u, data.q[j], data.v[j], data.theta0[j], fz)))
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


def _first_chirp(rig):
    seg = rig.segment == 0
    return type(rig)(rig.t[seg], rig.q[seg], rig.tau_motor[seg], rig.v[seg],
                     rig.theta0[seg])


def test_corrupt_region_is_skipped_and_counted(params, rig, tmp_path):
    # 500 bytes of garbage in the middle of the file: lcm.EventLog stops
    # there as if the log ended; the reader skips the region, counts it,
    # and the fit uses both halves
    one = _first_chirp(rig)
    path = _write_log(tmp_path / "ok.lcmlog", _events(one))
    raw = path.read_bytes()
    mid = len(raw) // 2 + 7
    bad = tmp_path / "corrupt.lcmlog"
    bad.write_bytes(raw[:mid] + bytes(np.random.default_rng(1).integers(
        0, 256, 500, dtype=np.uint8)) + raw[mid:])
    log = lcm.EventLog(str(bad), "r")
    n_lcm = 0
    while log.read_next_event() is not None:
        n_lcm += 1
    assert n_lcm < 0.55 * 2 * len(one.t)        # the first half only
    data, summary = load_friction_log(bad)
    assert summary.skipped_regions == 1 and summary.skipped_bytes >= 500
    # at most one status or command lost with the region (+ the first sample)
    assert len(one.t) - 3 <= len(data.t) <= len(one.t) - 1
    assert data.t[-1] == pytest.approx(one.t[-1] + 1.0, abs=1e-6)
    assert any("1 corrupt region" in n for n in data.notes)
    res = identify_friction(data, params)
    assert res.notes == list(data.notes)
    k = JOINT_NAMES.index("left_knee")
    assert res.fits["left_knee"].c1 == pytest.approx(params.drive.viscous[k],
                                                     rel=0.10)


def test_walking_log_is_refused_or_forced(params, rig, tmp_path, capsys):
    # a log whose feet carry the body (walking, standing): not a hung exo
    one = _first_chirp(rig)
    path = _write_log(tmp_path / "walk.lcmlog", _events(one, fz=400.0))
    data, _ = load_friction_log(path)
    with pytest.raises(FrictionCheckError, match="the feet carry load"):
        identify_friction(data, params)
    out = tmp_path / "out"
    argv = ["experiment", "friction", "--from-log", str(path), "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "not a hung-exo chirp recording" in err and "--force" in err
    assert not (out / "report.md").exists()
    assert main([*argv, "--force"]) == 0
    err = capsys.readouterr().err
    assert "WARNING (--force): the feet carry load (800 N" in err
    md = (out / "report.md").read_text()
    assert "**WARNING (identified with --force): the feet carry load" in md


def test_non_chirp_command_and_bad_fit_are_refused(params, rig):
    one = _first_chirp(rig)
    # a constant offset: not the zero-mean chirp of eq. 12
    off = type(one)(one.t, one.q, one.tau_motor + np.where(
        np.abs(one.tau_motor).max(axis=0) > 0.5, 10.0, 0.0), one.v, one.theta0)
    with pytest.raises(FrictionCheckError, match="not the zero-mean chirp"):
        identify_friction(off, params)
    # a stationary sine (its zero crossings do not speed up)
    sine = type(one)(one.t, one.q, np.where(
        np.abs(one.tau_motor).max(axis=0) > 0.5,
        10.0 * np.sin(2 * np.pi * 2.0 * one.t)[:, None], 0.0),
        one.v, one.theta0)
    with pytest.raises(FrictionCheckError, match="chirp speeds up"):
        identify_friction(sine, params)
    # the reversed sign of the torque column: friction "pushes" the motion
    flip = type(one)(one.t, one.q, -one.tau_motor, one.v, one.theta0)
    with pytest.raises(FrictionCheckError, match="negative friction"):
        identify_friction(flip, params)


@pytest.mark.parametrize("make_t, needle", [
    (lambda t: np.zeros_like(t), "t: constant"),
    (lambda t: t[::-1].copy(), "t: not increasing at sample 1, CSV row 3"),
    (lambda t: np.where(np.arange(t.size) >= 100, t + 0.5, t),
     "t: the sample period changes at sample 100, CSV row 102"),
])
def test_csv_time_errors_name_the_row(params, rig, tmp_path, capsys, make_t,
                                      needle):
    one = _first_chirp(rig)
    path = save_friction_csv(tmp_path / "bad_t.csv", FrictionData(
        make_t(one.t), one.q, one.tau_motor, one.v, one.theta0))
    with pytest.raises(FrictionCheckError, match=needle.replace("(", r"\(")):
        identify_friction(load_friction_csv(path), params)
    code = main(["experiment", "friction", "--from-log", str(path),
                 "--out", str(tmp_path / "o")])
    assert code == 2 and needle in capsys.readouterr().err
