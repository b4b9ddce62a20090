"""The simulated person walks its reference inside the exo (issue 11,
item 1): the logged ``human_q`` of a short walk, passive exo and WECC.

The person's joints are PD-tracked (station/person.py); the exo's cuffs and
footplates load them. Measured (9 s, default scenario, 1 cm swing
clearance): RMS error against the reference under 1° at hips and knees,
1.1° at the ankles, largest 2.5°. With the earlier 5 mm clearance the
passive exo's first swing stubbed the footplate's toe (the person lagged
the reference by 1-3°), the foot landed 0.5 m early and the gait never
recovered (RMS 10-19°): this test is the guard against such a rig. The
gait features of the logged walk are those of the reference
(test_station_gait.py) within the cuffs' play.
"""

import numpy as np
import pytest

from exo_drake.logs.gait_features import log_gait_features
from exo_drake.runs.simulation import run_simulation
from exo_drake.config.scenario import load_scenario
from exo_drake.station import make_station

pytestmark = pytest.mark.slow  # closed-loop simulations: -m 'not slow' skips

DURATION = 9.0   # s: two complete cycles per leg after the discarded 2 s


@pytest.fixture(scope="module", params=[
    ("none", "no-drive"), ("wecc", "on")], ids=["passive", "wecc"])
def walk(request):
    controller, drive = request.param
    s = load_scenario(None, [f"controller={controller}", f"drive={drive}",
                             f"duration={DURATION}"])
    r = run_simulation(s)
    ref = make_station(s).reference
    t = r.log["t"]
    q_ref = np.array([ref.evaluate(ti)[0][3:9] for ti in t])
    return r.log, ref, np.degrees(r.log["human_q"] - q_ref)


def test_person_follows_the_reference(walk):
    log, _, err = walk
    keep = log["t"] > 1.0
    rms = np.sqrt(np.mean(err[keep] ** 2, axis=0))
    # Measured: hips and knees <= 0.8 deg RMS, ankles 1.1; largest 2.5.
    assert np.all(rms < 2.0), rms
    assert np.max(np.abs(err[keep])) < 5.0


def test_logged_gait_has_the_references_features(walk):
    log, ref, _ = walk
    f = log_gait_features(log)
    assert f.n_cycles >= 2          # left 3-6 s, right 4.5-7.5 s
    # Stance by the force plates: the reference's toe-off (71 %) within the
    # plates' load threshold and the cuffs' play (measured 72 % passive,
    # 67.5 % WECC); the data's own toe-off at this speed 74.8 +- 4.7 %.
    assert abs(f.stance_fraction - ref.stance_fraction) < 0.05
    # Issue 11's slow-walking targets that the data set shares.
    assert f.hip_flexion_onset <= 0.62
    assert 28.0 <= f.hip_range_deg <= 40.0
    assert 30.0 <= f.knee_at_toe_off_deg <= 45.0
    assert 40.0 <= f.swing_knee_peak_deg <= 55.0
    assert 0.70 <= f.swing_knee_peak_at <= 0.78
    assert max(f.peak_speed.values()) <= 2.2 * 1.1   # reference <= 2.2
    assert f.swing_hip_acc <= 3.5
    # The data's loading response at 0.3 m/s: no knee flexion beyond a few
    # degrees (the reference 3.3 deg, the X2's knee stop at 0).
    assert f.loading_knee_flexion_deg <= 8.0
