"""exo_drake.api without a simulation: the log as a DataFrame, LCM logs as
DataFrames, scenario loading with overrides and its errors. (The notebook
test runs the simulations through it.)"""

from __future__ import annotations

import lcm
import numpy as np
import pytest

import exo_drake
from exo_drake import api
from exo_drake.logs.synthetic import synthetic_log
from exo_drake.hardware.lcmtypes import exo_command, exo_status
from exo_drake.config.scenario import ScenarioError


def test_log_dataframe_names_every_column_with_its_unit():
    log, _ = synthetic_log(duration=2.0)
    df = api.log_dataframe(log)
    assert df.index.name == "t [s]" and np.array_equal(df.index, log["t"])
    np.testing.assert_array_equal(df["q_LH [rad]"], log["q"][:, 1])
    np.testing.assert_array_equal(df["q_backpack [rad]"], log["q"][:, 0])
    np.testing.assert_array_equal(df["grf_right_Fz [N]"], log["grf_right"][:, 1])
    np.testing.assert_array_equal(df["motor_torque_RK [Nm]"],
                                  log["motor_torque"][:, 3])
    np.testing.assert_array_equal(df["gait_state"], log["gait_state"])
    # every array column becomes as many columns as it has components
    width = sum(1 if np.ndim(v) == 1 else np.shape(v)[1]
                for k, v in log.items() if k != "t")
    assert df.shape == (len(log["t"]), width)
    assert df.attrs["units"]["v_LK [rad/s]"] == "rad/s"
    assert df.attrs["units"]["alpha"] == ""


def test_log_dataframe_gives_the_net_force_in_newtons():
    """tau_int_fly_true mixes units: its base rows are the person's net
    force on the exo [N], the rest the felt torque [Nm]."""
    log, _ = synthetic_log(duration=2.0)
    n = len(log["t"])
    log["tau_int_fly_true"] = np.tile(np.arange(7.0), (n, 1))
    log["tau_int_joint_true"] = log["tau_int_fly_true"][:, 2:]
    df = api.log_dataframe(log)
    np.testing.assert_array_equal(df["tau_int_fly_true_Fz [N]"], 1.0)
    np.testing.assert_array_equal(df["tau_int_fly_true_RK [Nm]"], 6.0)
    np.testing.assert_array_equal(df["tau_int_joint_true_LH [Nm]"], 3.0)
    assert df.attrs["units"]["tau_int_fly_true_Fx [N]"] == "N"


def test_api_is_an_attribute_of_the_package():
    assert exo_drake.api is api
    with pytest.raises(AttributeError):
        exo_drake.nothing_here


def _status(k: int) -> bytes:
    m = exo_status()
    m.utime, m.sequence, m.num_joints = 3000 * k, k, 4
    m.joint_position = [0.1 * k, -0.2, 0.3, -0.4]
    m.joint_velocity = [0.0] * 4
    m.joint_torque = [1.0, 2.0, 3.0, 4.0]
    m.backpack_pitch, m.backpack_rate = 0.05, 0.0
    m.grf_left, m.grf_right = [10.0, 400.0], [0.0, 0.0]
    m.has_horizontal_grf, m.enable = True, True
    return m.encode()


def _command(k: int) -> bytes:
    m = exo_command()
    m.utime, m.status_sequence, m.num_joints = 3000 * k, k, 4
    m.motor_torque = [1.5 * k, 0.0, -2.0, 0.5]
    m.enable, m.controller_mode, m.fault_bits = True, 1, 4 * k
    return m.encode()


def test_read_lcm_log_gives_one_frame_per_known_channel(tmp_path):
    path = tmp_path / "exo.lcmlog"
    log = lcm.EventLog(str(path), "w", overwrite=True)
    for k in range(3):
        log.write_event(1_000_000 + 3000 * k, "EXO_STATUS", _status(k))
        if k < 2:
            log.write_event(1_000_500 + 3000 * k, "EXO_COMMAND", _command(k))
    log.write_event(1_010_000, "OTHER", b"not an exo message")
    log.close()
    frames = api.read_lcm_log(path)
    assert set(frames) == {"EXO_STATUS", "EXO_COMMAND"}
    st, cmd = frames["EXO_STATUS"], frames["EXO_COMMAND"]
    assert st.shape[0] == 3 and cmd.shape[0] == 2
    np.testing.assert_allclose(st.index, [0.0, 0.003, 0.006])
    np.testing.assert_allclose(cmd.index, [0.0005, 0.0035])
    np.testing.assert_allclose(st["joint_position_LH [rad]"], [0.0, 0.1, 0.2])
    assert list(st["grf_left_Fz [N]"]) == [400.0] * 3
    assert list(cmd["motor_torque_LH [Nm]"]) == [0.0, 1.5]
    assert list(cmd["fault_bits"]) == [0, 4]
    only = api.read_lcm_log(path, ["EXO_COMMAND"])
    assert list(only) == ["EXO_COMMAND"]


def test_load_scenario_takes_fields_and_overrides():
    sc = api.load_scenario(controller="simplified", duration=3.5,
                           overrides=["sensors.torque_noise_std=0.2"])
    assert (sc.controller_name, sc.duration, sc.sensors.torque_noise_std) == (
        "simplified", 3.5, 0.2)
    with pytest.raises(ScenarioError, match="controller"):
        api.load_scenario(controller="pid")


def test_simulate_refuses_fields_with_a_scenario_object():
    with pytest.raises(TypeError, match="dataclasses.replace"):
        api.simulate(api.load_scenario(), duration=1.0)


def test_a_folder_without_a_log_is_not_a_run(tmp_path):
    with pytest.raises(FileNotFoundError, match="no log.npz"):
        api.open_run(tmp_path)
