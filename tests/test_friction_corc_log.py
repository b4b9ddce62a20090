"""Friction identification from CORC's own X2 CSV log
(experiments/friction/corc_log.py) and `exo-drake experiment friction
--from-log` of one.

The logs here are written as CORC's LogHelper writes them (CORC
1d8dc3c746d86cb284a5a7501d62a32d99d67609): the header of the X2 demo's
columns (apps/X2DemoMachine/X2DemoMachine.cpp:45-69; a vector ``name`` of
size n as ``name_1, ..., name_n``, core/LogHelper.h:84-95; sizes
X2Robot.cpp:82-109: 4 joints, 5 generalized coordinates, 2 GRF sensors),
then per cycle the values as ``std::to_string`` prints them (C's "%f": 6
decimals), joined by ", " (LogHelper.h:112-122, 242-259).
"""

from __future__ import annotations

import dataclasses as dc
import json
import math

import numpy as np
import pytest

from exo_drake.cli.main import main
from exo_drake.config.params import JOINT_NAMES
from exo_drake.experiments.friction.corc_log import (CorcSummary,
                                                     load_corc_csv)
from exo_drake.experiments.friction.identification import identify_friction
from exo_drake.experiments.friction.log import (FrictionLogError,
                                                load_friction_log)
from exo_drake.hardware.x2.config import load_x2_config

# (name, size or None for a scalar), X2DemoMachine.cpp:45-69 in order
X2_DEMO_COLUMNS = [
    ("time", None), ("mode", None), ("JointPositions", 4),
    ("JointVelocities", 4), ("JointTorques", 4), ("DesiredJointTorques", 4),
    ("DesiredJointVelocities", 4), ("JointTorquesViaGauges", 4),
    ("gravitationTorque", 5), ("FrictionTorque", 5),
    ("InteractionForces", 5), ("SmoothedInteractionForces", 5),
    ("EstimatedAcceleration", 5), ("BackPackAngle", None),
    ("BackPackAngularVelocity", None), ("enableJoints", 4),
    ("greenButton", None), ("redButton", None), ("yellowButton", None),
    ("blueButton", None), ("GroundReactionForces", 2), ("GRFThresholds", 2),
    ("JointVelDerivativeCutOffFreq", None),
    ("BackpackVelDerivativeCutOffFreq", None),
    ("DynamicParametersCutOffFreq", None)]


def _header() -> str:
    names = []
    for name, n in X2_DEMO_COLUMNS:
        names += [name] if n is None else [f"{name}_{i}" for i in range(1, n + 1)]
    return ", ".join(names)


def _to_string(x) -> str:
    """std::to_string: "%d" for an int, "%f" for a double."""
    return str(x) if isinstance(x, int) else "%f" % x


def _line(t, q, v, desired, *, mode=5, backpack=math.pi / 2, grf=(0.0, 0.0),
          measured=None) -> str:
    """One logged cycle: angles and rates measured at its start, the torque
    its state set (DesiredJointTorques); the other columns as a hung exo's."""
    measured = desired if measured is None else measured
    vals = {"time": [float(t)], "mode": [int(mode)], "JointPositions": q,
            "JointVelocities": v, "JointTorques": measured,
            "DesiredJointTorques": desired, "BackPackAngle": [backpack],
            "enableJoints": [1.0, 1.0, 0.0, 0.0], "greenButton": [1.0],
            "GroundReactionForces": grf, "GRFThresholds": [100.0, 100.0],
            "JointVelDerivativeCutOffFreq": [10.0]}
    out = []
    for name, n in X2_DEMO_COLUMNS:
        out += [_to_string(x) for x in vals.get(name, [0.0] * (n or 1))]
    return ", ".join(out)


def _write(path, lines):
    path.write_text(_header() + "\n" + "\n".join(lines) + "\n")
    return path


def _ramp(n, t0=0.0, h=0.003, **kw):
    """n cycles whose values are distinct per line and joint: angle
    0.01 k + 0.1 j, rate 0.5 + j, desired torque k + 10 j."""
    return [_line(t0 + h * k, [0.01 * k + 0.1 * j for j in range(4)],
                  [0.5 + j for j in range(4)],
                  [float(k + 10 * j) for j in range(4)], **kw)
            for k in range(n)]


def test_pairing_signs_and_columns(tmp_path):
    lines = _ramp(30, backpack=math.pi / 2 + 0.02, grf=(3.0, 4.5))
    data, s = load_corc_csv(_write(tmp_path / "x2.csv", lines))
    assert isinstance(s, CorcSummary) and (s.lines, s.segments) == (30, 1)
    # line 0 has no torque acting before it: 29 samples, sample i = line i+1
    assert data.t.shape == (29,)
    np.testing.assert_allclose(data.t, 0.003 * np.arange(1, 30), atol=1e-9)
    k = np.arange(1, 30)[:, None]
    j = np.arange(4)[None, :]
    np.testing.assert_allclose(data.q, 0.01 * k + 0.1 * j, atol=1e-6)
    np.testing.assert_allclose(data.v, 0.5 + j + 0 * k, atol=1e-6)
    # the torque set in the previous cycle (line i), not line i+1's
    np.testing.assert_array_equal(data.tau_motor, (k - 1) + 10.0 * j)
    # CORC's backpack angle is pi/2 upright; theta0 = angle - pi/2
    np.testing.assert_allclose(data.theta0, 0.02, atol=1e-6)
    np.testing.assert_allclose(data.load, 7.5)      # both feet, N
    assert data.notes == ()


def test_the_configs_conventions_apply(tmp_path):
    cfg = load_x2_config()
    flipped = dc.replace(cfg, conventions=dc.replace(
        cfg.conventions, joint_sign=[-1, 1, 1, 1], backpack_sign=-1.0))
    data, _ = load_corc_csv(_write(tmp_path / "x2.csv", _ramp(
        25, backpack=math.pi / 2 + 0.02)), x2_config=flipped)
    assert data.q[0, 0] == pytest.approx(-0.01) and data.q[0, 1] == \
        pytest.approx(0.11)
    assert data.v[0, 0] == -0.5 and data.tau_motor[0, 0] == -0.0
    assert data.tau_motor[0, 1] == 10.0
    np.testing.assert_allclose(data.theta0, -0.02, atol=1e-6)


def test_dropped_lines_end_segments_and_are_counted(tmp_path):
    lines = _ramp(90)
    lines[20] = lines[20].replace("0.060000", "nan", 1)      # time not finite
    lines[40] = _line(0.120, [0.0] * 4, [0.0] * 4, [0.0] * 4, mode=4)
    lines[41] = _line(0.123, [0.0] * 4, [0.0] * 4, [0.0] * 4, mode=2)
    lines[60] = _line(0.100, [0.0] * 4, [0.0] * 4, [0.0] * 4)  # time back
    lines[89] = lines[89][:40]                   # unfinished last line
    del lines[70:72]                             # a 3-period gap
    data, s = load_corc_csv(_write(tmp_path / "x2.csv", lines))
    assert (s.bad_lines, s.velocity_mode, s.not_increasing) == (2, 2, 1)
    assert "line 22" in s.first_error            # the header is line 1
    # the line after each dropped one has no known torque acting: lines
    # 0, 21, 42, 61 give no sample; the gap only starts a segment
    assert s.segments == 5
    # 88 lines, 5 dropped, 4 without a known torque acting
    assert len(data.t) == 88 - 5 - 4
    assert len(data.notes) == 3
    # each sample still carries the previous line's torque
    assert np.all(np.diff(data.t) > 0)


def test_unusable_files_say_why(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text(_header().replace("DesiredJointTorques_3", "X") + "\n"
                   + "\n".join(_ramp(30)) + "\n")
    with pytest.raises(ValueError, match="missing DesiredJointTorques_3"):
        load_corc_csv(bad)
    short = _write(tmp_path / "short.csv", _ramp(10))
    with pytest.raises(FrictionLogError, match="9 usable samples"):
        load_friction_log(short)


def test_a_simulated_chirp_logged_by_corc_gives_its_coefficients(
        params, friction_rig, tmp_path, capsys):
    """The rig's two chirps (eq. 12, 10 and 15 Nm, T = 12 s, left leg)
    written as CORC's log of them: line k holds the angles and rates of
    sample k and the torque the state set for the next cycle (the rig's
    torque of sample k+1), 6 decimals, the second chirp 1 s after the
    first (a gap: two segments). Identified through `--from-log`: the
    fit equals the rig's own (the same samples; only the 6-decimal
    rounding differs, < 0.5 %) and is within 10 % of the c0, c1 the rig
    was simulated with (params.drive; the tolerance the project's other
    log readers are held to, Issue 5) with R^2 > 0.9."""
    rig = friction_rig["left"]
    lines, t0 = [], 0.0
    for k in range(2):
        seg = np.flatnonzero(rig.segment == k)
        for a, b in zip(seg[:-1], seg[1:]):
            lines.append(_line(t0 + rig.t[a] - rig.t[seg[0]], rig.q[a],
                               rig.v[a], rig.tau_motor[b],
                               backpack=math.pi / 2 + rig.theta0[a]))
        t0 += rig.t[seg[-1]] - rig.t[seg[0]] + 1.0
    path = _write(tmp_path / "05-03-2024_10-00-00.csv", lines)
    data, summary = load_friction_log(path)
    assert isinstance(summary, CorcSummary) and summary.segments == 2
    fit = identify_friction(data, params)
    direct = identify_friction(rig, params)
    for name in ("left_hip", "left_knee"):
        j = JOINT_NAMES.index(name)
        f = fit.fits[name]
        assert f.c0 == pytest.approx(direct.fits[name].c0, rel=5e-3), name
        assert f.c1 == pytest.approx(direct.fits[name].c1, rel=5e-3), name
        assert f.c0 == pytest.approx(params.drive.coulomb[j], rel=0.10), name
        assert f.c1 == pytest.approx(params.drive.viscous[j], rel=0.10), name
        assert f.r2 > 0.9, name
    out = tmp_path / "report"
    assert main(["experiment", "friction", "--from-log", str(path), "--out",
                 str(out)]) == 0
    assert "CORC X2 log" in capsys.readouterr().err
    res = json.loads((out / "results.json").read_text())
    for name in ("left_hip", "left_knee"):
        assert res["friction"]["joints"][name]["c0"] == pytest.approx(
            fit.fits[name].c0, rel=1e-9)
