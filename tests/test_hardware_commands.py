"""`exo-drake hardware | sim-hardware | replay`: start-up on memq://null,
the lockstep run folder, replay of its LCM log, clear errors for bad flags.
(All memq://; the two-process run over udpm:// is
tests/test_hardware_two_process.py.)"""

from __future__ import annotations

import json

import numpy as np
import pytest

from exo_drake.cli.main import main


def test_hardware_without_robot_waits_and_sends_nothing(capsys):
    # memq://null, no robot: starts, waits for statuses, sends nothing (the
    # loop is driven by the robot's statuses), stops after --duration
    assert main(["hardware", "--duration", "0.05", "--timing",
                 "--insecure"]) == 0
    out = capsys.readouterr().out
    assert "0 statuses received, 0 answered" in out
    assert "0 commands sent" in out and "timing: 0 statuses" in out


def test_the_bus_is_the_scenarios_and_lcm_url_overrides_it(capsys):
    # The scenario's lcm_buses.default is the bus; --lcm-url (its lcm_url
    # shorthand) replaces the file's; --lcm-url and a --set of the same
    # field are one field given twice.
    for argv, url in (([], "memq://null"),
                      (["--set", "lcm_buses.default.lcm_url=memq://mine"],
                       "memq://mine"),
                      (["--lcm-url", "memq://flag"], "memq://flag")):
        assert main(["hardware", "--duration", "0.01", "--insecure",
                     *argv]) == 0
        assert f" on {url} (status" in capsys.readouterr().out
    with pytest.raises(SystemExit) as e:
        main(["hardware", "--duration", "0.01", "--insecure", "--set",
              "lcm_buses.default.lcm_url=memq://mine", "--lcm-url",
              "memq://flag"])
    assert "both give lcm_buses.default.lcm_url; give it once" in str(e.value)
    with pytest.raises(SystemExit) as e:
        main(["sim-hardware", "--lockstep", "--set",
              "lcm_url=udpm://239.255.76.67:7667?ttl=0"])
    assert "--lockstep runs both sides in one process over memq://" in str(
        e.value)


@pytest.mark.parametrize("argv, flag", [
    (["hardware", "--lcm-url", ""], "--lcm-url"),
    (["hardware", "--lcm-url", "udp://1.2.3.4"], "--lcm-url"),
    (["hardware", "--status-channel", "A B"], "--status-channel"),
    (["hardware", "--timeout", "-1"], "--timeout"),
    (["sim-hardware", "--lockstep", "--lcm-url", "udpm://239.255.76.67:7667"],
     "--lcm-url"),
    (["sim-hardware", "--realtime"], "--realtime"),
    (["sim-hardware", "--command-channel", "EXO_STATUS"], "--status-channel"),
    (["sim-hardware", "--set", "time_step=0.007"], "time_step"),
    (["sim-hardware", "--status-jitter", "0.01"], "--status-jitter"),
    (["sim-hardware", "--status-drop", "0.9"], "--status-drop"),
    (["sim-hardware", "--clock-drift", "0.5"], "--clock-drift"),
    (["sim-hardware", "--command-wait", "2"], "--command-wait"),
    (["sim-hardware", "--lockstep", "--status-drop", "0.01"], "two-process"),
    (["replay", "no_such.lcmlog"], "LOG"),
])
def test_bad_flags_name_the_flag(argv, flag):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert flag in str(e.value.code) and "error" in str(e.value.code)


def test_lockstep_run_folder_and_replay(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["sim-hardware", "--lockstep", "--duration", "0.15",
                 "--out", str(out), "--set", "person.motion=stand"]) == 0
    text = capsys.readouterr().out
    assert "wecc / transparent / drive on" in text and "run folder" in text
    for name in ("scenario.yaml", "log.npz", "metrics.json", "exo.lcmlog"):
        assert (out / name).is_file(), name
    m = json.loads((out / "metrics.json").read_text())
    assert m["lcm"]["lcm_events"] == 2 * 51  # 51 statuses + 51 commands
    with np.load(out / "log.npz") as f:
        online = f["tau_int_estimate"]
    # replay picks the subject/controller from the run folder's scenario
    assert main(["replay", str(out / "exo.lcmlog"), "--no-plots"]) == 0
    text = capsys.readouterr().out
    assert "51 matched, max |difference| 0 Nm" in text
    assert "51 statuses: 51 answered by exactly one enabled command" in text
    assert m["lcm"]["answers"]["answered_once"] == 51
    r = json.loads((out / "replay" / "metrics.json").read_text())
    assert r["ground_truth"] is False
    assert r["interaction_torque_nm_per_kg"]["hip"]["whole"]["true"] is None
    with np.load(out / "replay" / "log.npz") as f:
        np.testing.assert_array_equal(f["tau_int_estimate"], online)
    # with plots: the time series always; 0.15 s of standing has no gait
    # cycle, and replay says which heel strikes each leg had
    assert main(["replay", str(out / "exo.lcmlog"), "--out",
                 str(tmp_path / "plots")]) == 0
    text = capsys.readouterr().out
    assert (tmp_path / "plots" / "replay_time_series.png").stat().st_size > 5000
    assert not (tmp_path / "plots" / "interaction_estimate.png").exists()
    assert "plots: no gait-cycle plots: the log has no complete gait cycle" in text
    assert "left leg" in text and "right leg" in text
