"""The simulated exo and the hardware controller wired ONLY through LCM
(one process, one DrakeLcm("memq://"), the robot loop and the LCM-driven
controller loop called in turn) against the directly wired simulation;
robot-side watchdog and dead-man; replay of the recorded LCM log."""

from __future__ import annotations

import dataclasses as dc

import numpy as np
import pytest

from exo_drake.hardware.lcm_log import read_events
from exo_drake.runs.lockstep import Lockstep, scenario_controller
from exo_drake.runs.replay import replay_log
from exo_drake.hardware.robot_safety import RobotFault
from exo_drake.config.params import load_params
from exo_drake.ports import Fault
from exo_drake.runs.simulation import (add_paper_basis, compute_metrics,
                                       controller_config, run_simulation)
from exo_drake.config.scenario import load_scenario

pytestmark = pytest.mark.slow  # closed-loop simulations: -m 'not slow' skips

# Expected difference between the two wirings: none. The lockstep timing is
# that of the direct wiring (docs/architecture.md, "Hardware over LCM"):
# status k carries the sensor holds a direct controller reads at t_k,
# command k reaches the same plant step, and LCM encodes IEEE doubles
# exactly. So the runs agree to rounding-free equality; 1e-9 is the stated
# tolerance (it would catch a one-tick shift, which changes the torques by
# whole Nm).
TOL = 1e-9


# The decoder's plausibility checks and the robot-side limits are turned
# off for the wiring comparison: the directly wired simulation has neither
# (they change the run once a reading is implausible, e.g. a gauge at a
# knee end-stop contact: test_checks_change_nothing_while_plausible).
PARAMS = load_params()
NO_CHECKS = dc.replace(PARAMS, plausibility=dc.replace(PARAMS.plausibility,
                                                       enabled=False))


@pytest.fixture(scope="module")
def walking(tmp_path_factory):
    """2 s of walking with the closed-loop WECC controller, both wirings;
    the lockstep run records its LCM log."""
    scenario = load_scenario(None, ["duration=2.0"])
    direct = run_simulation(scenario)
    path = tmp_path_factory.mktemp("lcm") / "exo.lcmlog"
    ls = Lockstep(scenario, NO_CHECKS, robot_limits=False, record=path)
    ls.run(scenario.duration)
    ls.close()
    # run_lockstep's log: the collected one with the paper's basis
    log = add_paper_basis(ls.collect_log(), controller_config(scenario),
                          ls.params)
    return scenario, direct, ls, log, path


def _nested(a, b, path=""):
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for k in a:
            _nested(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, float):
        assert abs(a - b) <= TOL, (path, a, b)


def test_lcm_wiring_equals_direct_wiring(walking):
    scenario, direct, ls, log, _ = walking
    ref = direct.log
    assert len(log["t"]) == len(ref["t"]) == 667  # t = 0 .. 1.998 s
    for key in ref:
        np.testing.assert_allclose(log[key], ref[key], rtol=0, atol=TOL,
                                   err_msg=key)
    # not a trivial agreement: the controller commanded real torques
    assert np.max(np.abs(ref["motor_torque"])) > 10.0
    # the robot applied exactly the command (row 0: before any command)
    np.testing.assert_array_equal(log["bridge_motor_torque"][1:],
                                  log["motor_torque"][1:])
    assert log["bridge_fault"][0] == RobotFault.COMMAND_STALE
    assert not np.any(log["bridge_fault"][1:])
    assert not np.any(log["status_fault"])
    # every status answered: status k consumed at controller tick k
    np.testing.assert_array_equal(log["status_sequence"], np.arange(667))


def test_checks_change_nothing_while_plausible(walking):
    # with the default checks on, the run is the direct one tick for tick
    # up to the first status whose gauge the decoder holds (beyond +-100 Nm
    # or changing by more than 60 Nm a period: in this walk the first knee
    # end-stop contact, at 0.59 s). The leg is at its stop there, so the
    # reading is held without a fault (docs/architecture.md "Joint stops"):
    # no status of the 1 s walk is flagged and no torque exceeds 80 Nm
    scenario, direct, _, _, _ = walking
    ls = Lockstep(scenario)
    ls.run(1.0)
    log, ref = ls.collect_log(), direct.log
    g = log["joint_torque_measured"]
    step = np.abs(np.diff(g, axis=0, prepend=g[:1]))
    held = np.flatnonzero((np.abs(g) > 100.0).any(axis=1)
                          | (step > 60.0).any(axis=1))
    assert held.size and 150 < held[0] < 250, held[:5]
    first = held[0]
    for key in ("q", "v", "motor_torque", "tau_int_true"):
        np.testing.assert_allclose(log[key][:first + 1], ref[key][:first + 1],
                                   rtol=0, atol=TOL, err_msg=key)
    assert not np.any(log["status_fault"]), np.flatnonzero(log["status_fault"])
    assert np.max(np.abs(log["bridge_motor_torque"])) <= 80.0


def test_interaction_metrics_equal(walking):
    scenario, direct, _, log, _ = walking
    m = compute_metrics(scenario, log, realtime_factor=0.0, duration=2.0)
    ref = direct.metrics
    assert m["interaction_torque_nm_per_kg"]["hip"]["whole"]["true"] > 0.05
    _nested(m["interaction_torque_nm_per_kg"],
            ref["interaction_torque_nm_per_kg"])
    _nested(m["estimator_error_nm_per_kg"], ref["estimator_error_nm_per_kg"])
    assert m["max_abs_motor_torque_nm"] == ref["max_abs_motor_torque_nm"]
    assert m["saturated_ticks"] == ref["saturated_ticks"]


def test_replay_reproduces_online_estimate(walking):
    scenario, _, ls, log, path = walking
    events = read_events(path)
    # both channels, one message per tick each: status k at t_k and
    # command k at t_k + 30 us, k = 0..666
    assert {e.channel for e in events} == {"EXO_STATUS", "EXO_COMMAND"}
    r = replay_log(path, ls.params, controller=scenario_controller(
        scenario, ls.params))
    assert r.num_status == 667 and r.num_command == 667
    n = len(log["t"])
    np.testing.assert_allclose(r.log["tau_int_estimate"][:n],
                               log["tau_int_estimate"], rtol=0, atol=TOL)
    for key in ("q", "grf_left", "gait_state", "alpha", "motor_torque"):
        np.testing.assert_allclose(r.log[key][:n], log[key], rtol=0,
                                   atol=TOL, err_msg=key)
    assert r.commands_matched == 667 and r.command_max_abs_diff == 0.0
    assert np.all(np.isnan(r.log["tau_int_true"]))  # no ground truth
    # the log's own account: every status answered by exactly one enabled
    # command, latency 0 (the recorder stamps each message with its clock)
    a = r.answers
    assert (a.statuses, a.answered_once, a.answered_twice, a.unanswered) == (
        667, 667, 0, 0)
    assert a.latency_max_us == 0.0


def _standing(**kw) -> Lockstep:
    ls = Lockstep(load_scenario(None, ["person.motion=stand"]), **kw)
    for _ in range(20):
        ls.step()
    return ls


def _bridge(ls: Lockstep):
    d, ctx = ls.robot.diagram, ls.robot.diagram.GetMyContextFromRoot(
        ls.robot_sim.get_context())
    return (d.GetOutputPort("bridge_motor_torque").Eval(ctx).copy(),
            int(d.GetOutputPort("bridge_fault").Eval(ctx)[0]))


def test_robot_watchdog_commands_stop_then_recover():
    ls = _standing()
    tau, fault = _bridge(ls)
    assert fault == 0 and np.max(np.abs(tau)) > 1.0
    frozen = []
    for _ in range(5):       # the controller stops answering
        ls.step(controller=False)
        frozen.append(_bridge(ls))
    # two missed commands tolerated (torque held), the third -> zero
    assert [f for _, f in frozen] == [0, 0] + [RobotFault.COMMAND_STALE] * 3
    np.testing.assert_array_equal(frozen[1][0], tau)
    for t, _ in frozen[2:]:
        assert list(t) == [0.0] * 4
    # resume: 6 statuses wait; the LCM-driven loop answers the newest, in
    # one tick, and skips the 5 others; the robot latches that answer:
    # torque again at once
    k_last = max(ls.rows)
    ls.step()
    loop = ls.controller_loop
    assert max(ls.rows) == k_last + 1 and loop.num_skipped == 5
    tau, fault = _bridge(ls)
    assert fault == 0 and np.max(np.abs(tau)) > 1.0
    assert loop.num_answered == ls.k - 5


def test_e_stop_shuts_down_until_dead_man_cycle():
    ls = _standing()
    assert np.max(np.abs(_bridge(ls)[0])) > 1.0
    ls.set_e_stop(True)
    ls.step()
    tau, fault = _bridge(ls)
    assert list(tau) == [0.0] * 4 and fault & RobotFault.E_STOP
    ls.set_e_stop(False)
    for _ in range(3):
        ls.step()
    # latched: the status reports the exo disabled, the controller answers
    # with zero (DISABLED), the robot stays off
    tau, fault = _bridge(ls)
    assert list(tau) == [0.0] * 4 and fault & RobotFault.E_STOP
    assert ls.rows[ls.k - 1]["status_fault"][0] == Fault.DISABLED
    ls.set_dead_man(False)
    ls.step()
    ls.set_dead_man(True)
    ls.step()       # re-armed at this latch; the status of the next tick
    ls.step()       # says enabled and its answer has torque
    tau, fault = _bridge(ls)
    assert fault == 0 and np.max(np.abs(tau)) > 1.0


def test_dead_man_released_zero_torque():
    ls = _standing()
    assert np.max(np.abs(_bridge(ls)[0])) > 1.0
    ls.set_dead_man(False)
    ls.step()
    # the status of this tick says enable = false: the robot zeroes by its
    # own dead-man check, and the controller's answer is disabled too
    tau, fault = _bridge(ls)
    assert list(tau) == [0.0] * 4
    assert fault == RobotFault.DEAD_MAN | RobotFault.COMMAND_DISABLED
    assert ls.rows[ls.k - 1]["status_fault"][0] == Fault.DISABLED
    ls.set_dead_man(True)
    ls.step()  # pressed again: that status's answer has torque at once
    tau, fault = _bridge(ls)
    assert fault == 0 and np.max(np.abs(tau)) > 1.0
