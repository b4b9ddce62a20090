"""Closed loop of the simulated person + exo + controller (docs/architecture.md,
"Closed-loop stability").

Before the fix the WECC loop chattered tick to tick at the ±80 Nm torque
limit (|Δτ_motor| = 160 Nm) even standing still: the strain-gauge torque
reaches the motor command with a per-tick gain 1 − J/m_virt of −3 … −9
(J = link + rotor inertia), and the station added a second tick of delay.
The fix (one-tick sensor timing, a 10 Hz low-pass of the measured residual
of the estimate, 2 Hz along the double-stance co-contraction pattern) is
checked here on short runs; the numbers in the comments were measured on
this scenario (cohort-mean subject, 1 ms plant step). Total ≈ 20 s of wall
time.
"""

import numpy as np
import pytest

from exo_drake.dynamics.whole_body import WholeBodyDynamics
from exo_drake.logs.metrics import summarize
from exo_drake.runs.simulation import run_simulation
from exo_drake.config.scenario import load_scenario
from exo_drake.station import make_station

pytestmark = pytest.mark.slow  # closed-loop simulations: -m 'not slow' skips

SKIP = int(round(0.3 / 0.003))   # the first 0.3 s: start-up transient
_RUNS: dict = {}


def run(controller: str, motion: str, duration: float) -> dict:
    """The log of one run (cached: each configuration is simulated once)."""
    key = (controller, motion, duration)
    if key not in _RUNS:
        # The thresholds below were measured at a 1 ms plant step. The
        # sensors sample one plant step before each tick, so the loop
        # latency depends on the step; at the 1.5 ms scenario default the
        # walking run's longest >20 Nm burst is 17 ticks (noted in the
        # closing note of the controllers work), not the 5 measured here.
        s = load_scenario(None, [f"controller={controller}",
                                 f"person.motion={motion}",
                                 f"duration={duration}", "time_step=0.001"])
        _RUNS[key] = run_simulation(s)
    return _RUNS[key]


def tick_jumps(log) -> np.ndarray:
    """max over joints of |τ_motor[k+1] − τ_motor[k]| after the start-up."""
    u = log["motor_torque"][SKIP:]
    return np.abs(np.diff(u, axis=0)).max(axis=1)


@pytest.mark.parametrize("controller, motion", [
    ("wecc", "stand_left"), ("wecc", "stand"), ("simplified", "stand")])
def test_standing_does_not_chatter(controller, motion):
    log = run(controller, motion, 1.2).log
    # Measured: max |Δτ| 0.25 Nm (WECC, one leg), 0.07 Nm (WECC, both
    # legs), 0.6 Nm (simplified); max |τ| 5.9 / 4.1 / 6.9 Nm. Before the
    # fix: ±80 Nm every tick. 5 Nm and half the 80 Nm limit separate the two.
    assert tick_jumps(log).max() < 5.0
    assert np.abs(log["motor_torque"][SKIP:]).max() < 40.0
    # The force plates carry the weight from the first tick: no flight
    # state at start (it used to last the 150 ms debounce).
    assert not np.any(log["gait_state"] == 0)


def test_standing_on_one_leg_wecc_lowers_interaction():
    wecc = np.abs(run("wecc", "stand_left", 1.2).log["tau_int_true"][SKIP:, 1:])
    none = np.abs(run("none", "stand_left", 1.2).log["tau_int_true"][SKIP:, 1:])
    # Mean |τ_int| over hips and knees: WECC 0.96 Nm, no controller (drives
    # on) 1.79 Nm. The lifted (right) leg: its hip 0.2 vs 3.7 Nm -- WECC
    # carries the exo leg's weight and friction, the user no longer does.
    assert wecc.mean() < 0.75 * none.mean()
    assert wecc[:, 2].mean() < 0.3 * none[:, 2].mean()


def test_walking_wecc_is_stable_and_lowers_stance_interaction():
    r_w, r_n = run("wecc", "walk", 5.0), run("none", "walk", 5.0)
    jumps = tick_jumps(r_w.log)
    # No sustained chatter: a few heel-strike / knee-limit transients (7.1 %
    # of the ticks jump by more than 20 Nm, in bursts of at most 6 ticks)
    # instead of the ±80 Nm chatter of every tick before the fix.
    big = jumps > 20.0
    assert big.mean() < 0.10
    longest = max((len(b) for b in "".join("1" if x else "0" for x in big)
                   .split("0")), default=0)
    assert longest <= 15
    assert np.abs(r_w.log["motor_torque"]).max() <= 80.0 + 1e-9
    # Start-up: the drive springs start wound to the holding torque
    # (Station.holding_torque), so the first commands are 44 Nm at most
    # (0.1 s measured); with unloaded springs the links sagged into the
    # cuffs and the first command was at the 80 Nm limit on two joints.
    assert np.abs(r_w.log["motor_torque"][:34]).max() < 60.0
    m = 71.6  # cohort-mean subject (scenario default)
    w = summarize(r_w.log, m, discard_s=1.0)["interaction_torque_nm_per_kg"]
    n = summarize(r_n.log, m, discard_s=1.0)["interaction_torque_nm_per_kg"]
    # Stance, true τ_int [Nm/kg], on the rig with the shoes in the
    # footplates and the compliant drive: WECC hip 0.38, knee 0.16 without
    # the joint-stop gate, knee 0.188 with it (the knee residual dropped
    # while the knee sits on its stop, docs/architecture.md "Joint stops");
    # no controller with drives on (rotor inertia and friction felt) hip
    # 0.48, knee 0.215. (Most of the stance interaction is in double stance,
    # which WECC's estimate misses: docs/results.md.)
    assert w["hip"]["stance"]["true"] < 0.9 * n["hip"]["stance"]["true"]
    assert w["knee"]["stance"]["true"] < 0.92 * n["knee"]["stance"]["true"]


def test_stance_truth_is_felt_minus_the_net_force_lever():
    """The logged felt torque and the person's net force close the
    stance-coordinate truth (station/cuffs.py): with the right foot in the
    air (its plate reads 0 N, so α = 1) the truth is the left-stance one,
    τ_ls = felt − J_a,lᵀ f_int, J_a,l the left ankle's [x, z] Jacobian in
    the flight model -- the moment of the person's net force about the
    pinned ankle. The logged q are the encoders, on the motor side of the
    compliant drive (a few mrad from the links): 0.5 Nm against truths of
    tens of Nm."""
    r = run("wecc", "walk", 5.0)
    log = r.log
    sel = np.flatnonzero((log["grf_right"][:, 1] == 0.0)
                         & (log["grf_left"][:, 1] > 100.0))
    assert sel.size > 100
    wbd = WholeBodyDynamics(make_station(r.scenario).params)  # subject-fitted
    err = []
    for k in sel[::10]:
        J = wbd.flight_ankle_jacobian("left", np.r_[0.0, 0.0, log["q"][k]])
        fly = log["tau_int_fly_true"][k]
        pred = log["tau_int_joint_true"][k] - J[:, 2:].T @ fly[:2]
        err.append(np.abs(pred - log["tau_int_true"][k]).max())
    assert np.max(np.abs(log["tau_int_true"][sel][:, 1])) > 20.0
    assert max(err) < 0.5
