"""A low-impedance person reaches its reference gait by learning its
feed-forward (issue 15, item 4): the literature impedance
(models/person_impedance.yaml) with ``person.learn_feedforward``, in the
passive exo (no controller, no drive: the person carries the exo's legs).

Convergence measure (person_learning.stride_tracking_error): the RMS of
each hip and knee angle against the reference per stride, below 2° (the
stiff default person's bound in test_person_gait.py, measured 0.8-0.9°) in
every stride, and the gait features of the walk after the relaxation
(t > 12 s: 1 stiff stride + 3 relaxing) those of the reference.

Measured (30 s, 10 strides): with learning every stride ≤ 1.3° (the first
stride, still stiff, 0.5°; strides 4-9 at the full literature impedance
1.0-1.3°); without learning the person leaves the reference while it
relaxes (stride 2: 13.7° at the left knee) and walks a different gait,
24.9° RMS at the knees from stride 4 on, 41° of knee flexion in loading,
86 % stance. Without the relaxation (``relax_strides=0``) the first
stride already starts at 22° and learning (L = 0.5) does not recover it
in 10 strides: the relaxation is part of the model (docs/architecture.md).
"""

import numpy as np
import pytest

from exo_drake.logs.gait_features import log_gait_features
from exo_drake.runs.simulation import run_simulation
from exo_drake.config.scenario import load_scenario
from exo_drake.station import make_station
from exo_drake.station.person_learning import stride_tracking_error

pytestmark = pytest.mark.slow

DURATION = 21.0      # 7 strides of 3 s
RELAXED = 12.0       # s: end of the relaxation (1 + 3 strides)
HIPS_KNEES = [0, 1, 3, 4]


@pytest.fixture(scope="module", params=[True, False],
                ids=["learning", "no-learning"])
def walk(request):
    s = load_scenario(None, ["controller=none", "drive=no-drive",
                             "person.impedance=literature",
                             f"person.learn_feedforward={str(request.param).lower()}",
                             f"duration={DURATION}"])
    r = run_simulation(s)
    ref = make_station(s).reference
    err = stride_tracking_error(r.log["t"], r.log["human_q"], ref)
    return request.param, r.log, ref, err


def test_learning_person_tracks_every_stride_and_the_other_does_not(walk):
    learning, _, _, err = walk
    assert err.shape == (7, 6)
    worst = err[:, HIPS_KNEES].max(axis=1)
    if learning:
        # Measured at most 1.3 deg in every stride (30 s).
        assert np.all(worst < 2.0), worst
    else:
        # Measured 24.9 deg from stride 4 on (the relaxed person).
        assert np.all(worst[4:] > 10.0), worst


def test_learnt_walk_has_the_references_features(walk):
    learning, log, ref, _ = walk
    f = log_gait_features(log, discard_s=RELAXED)
    assert f.n_cycles >= 2
    ok = (abs(f.stance_fraction - ref.stance_fraction) < 0.05   # 72 %, 86 %
          and f.loading_knee_flexion_deg <= 8.0                 # 3.2, 41 deg
          and 40.0 <= f.swing_knee_peak_deg <= 55.0             # 48.5, 36
          and 28.0 <= f.hip_range_deg <= 40.0)                  # 33.4, 26.8
    assert ok == learning, f
