"""Walking on the treadmill in the exo with zero motor command.

No-drive (the paper's passive baseline): stance feet do not slide, exo and
person stay upright, heel strikes follow the 40 bpm metronome (1.5 s).
Drives on with zero command (the heaviest case: 1.87 kg m² per joint and
Table III friction) still walks upright. Time-step convergence: the mean
absolute true interaction torques at Δt and Δt/2 agree within 5%.
"""

import numpy as np
import pytest

from _station_sim import (body_point_track, contact_segments, heel_strikes,
                          run_station)

from exo_drake.station.exo_plant import drive_index_map
from exo_drake.config.scenario import Scenario

pytestmark = pytest.mark.slow  # closed-loop simulations: -m 'not slow' skips

DURATION = 4.6   # s: three heel strikes of each foot


@pytest.fixture(scope="module")
def passive_walk():
    return run_station(["drive=no-drive", "controller=none",
                        "time_step=0.0015"], duration=DURATION)


def _slips(station, logs):
    """Largest fore-aft slide [m] of any heel/ball contact point of the
    person's and the exo's feet over one continuous ground contact."""
    a = station.anthro
    worst = {}
    for side in ("left", "right"):
        for who, bodies in (("person", station.person.bodies),
                            ("exo", station.exo.bodies)):
            for name, p in (("heel", [-a.heel_back, 0, -a.ankle_height]),
                            ("ball", [a.ball_forward, 0, -a.ankle_height])):
                track = body_point_track(station, logs["plant_state"],
                                         bodies[f"{side}_foot"], p)
                segs = contact_segments(track[:, 2])
                worst[f"{who}_{side}_{name}"] = max(
                    [np.ptp(track[s, 0]) for s in segs], default=0.0)
    return worst


def test_stance_feet_do_not_slide(passive_walk):
    station, logs = passive_walk
    slips = _slips(station, logs)
    # Issue 4: the stance foot slides < 1 cm per step. The reference keeps
    # every pivot fixed (gait_reference.py), so only contact compliance,
    # the regularised friction of SAP and the cuffs move the feet.
    assert max(slips.values()) < 0.01, slips
    # The person's own feet, whose pivots the reference fixes, much less.
    assert max(v for k, v in slips.items() if k.startswith("person")) < 0.003


def test_exo_and_person_upright(passive_walk):
    station, logs = passive_walk
    x = logs["plant_state"]
    q_hip_z = x[:, station.person.joints["pelvis_z"].position_start()]
    # Backpack pitch θ0 (IMU) stays within a few degrees of upright.
    assert np.max(np.abs(logs["backpack_pitch"])) < np.radians(6)
    # The hip axis stays within the reference band (0.89-0.92 m): no fall.
    assert 0.85 < q_hip_z.min() and q_hip_z.max() < 0.95
    # Exo backpack on the person's hip axis (trunk brace): < 2 cm apart.
    ex = x[:, station.exo.planar.position_start()]
    px = x[:, station.person.joints["pelvis_x"].position_start()]
    assert np.max(np.abs(ex - px)) < 0.02
    assert np.all(np.isfinite(x))


def test_heel_strikes_every_step_time(passive_walk):
    _, logs = passive_walk
    t, g = logs["t"], logs["grf_true"]
    left = heel_strikes(t, g[:, 1])
    right = heel_strikes(t, g[:, 3])
    strikes = np.sort(np.concatenate([left, right]))
    # (t = 0 starts in double support: the first strikes follow a swing.)
    # 40 bpm metronome: a heel strike every 1.5 s, alternating feet.
    assert len(strikes) >= 3
    np.testing.assert_allclose(np.diff(strikes), 1.5, atol=0.1)
    for a_, b_ in zip(strikes[:-1], strikes[1:]):
        assert (a_ in left) != (b_ in left)


def test_drives_on_zero_command_still_walks():
    station, logs = run_station(["drive=on", "controller=none",
                                 "time_step=0.0015"], duration=3.2)
    # Zero command: the drives only resist (rotor inertia + friction), so
    # the person drags the exo: large interaction torques, but no fall.
    assert np.max(np.abs(logs["backpack_pitch"])) < np.radians(15)
    assert np.all(np.isfinite(logs["plant_state"]))
    np.testing.assert_array_equal(logs["motor_torque_applied"], 0.0)
    # Friction resists: it has the sign of the velocity of the drive
    # coordinate it acts on (the rotor side of the compliant drive).
    nq = station.plant.num_positions()
    _, vi = drive_index_map(station.plant, station.exo)
    v = logs["plant_state"][:, nq + vi]
    f = logs["friction_torque"]
    moving = np.abs(v) > 0.05
    assert np.all(np.sign(f[moving]) == np.sign(v[moving]))
    # The drag is felt: swing-phase knee torques far above the passive exo.
    assert np.max(np.abs(logs["tau_int_joint_true"][:, [2, 4]])) > 30.0


def test_time_step_convergence():
    """Mean |τ_int| per coordinate at the default Δt (1.5 ms) and Δt/2
    within 5% (the plant alone; tests/test_time_step.py: closed loop)."""
    out = []
    for dt in (Scenario().time_step, Scenario().time_step / 2):
        _, logs = run_station(["drive=no-drive", "controller=none",
                               f"time_step={dt}"], duration=2.0)
        m = logs["t"] > 0.5
        out.append(np.mean(np.abs(logs["tau_int_true"][m]), axis=0))
    np.testing.assert_allclose(out[0], out[1], rtol=0.05)
