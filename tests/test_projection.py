"""The protocol's projected wall time (experiments/protocol/projection.py,
``exo-drake bench``): what is planned and how the measured costs add up,
for ``exo-drake experiment all`` and for the paper's protocol alone
(``--conditions no-drive,simplified,wecc``). The measuring itself runs in
tests/test_bench.py."""

import dataclasses as dc

from exo_drake.experiments.protocol.experiment import (plan_friction,
                                                       plan_trials)
from exo_drake.experiments.protocol.options import PAPER_CONDITIONS
from exo_drake.experiments.protocol.projection import (projected,
                                                       protocol_config)

# a made-up cost per trial of each condition [s]: distinct powers of two,
# so that every sum below says which trials it counted
TRIAL_S = {"transparency/no-drive": 1.0, "transparency/simplified": 2.0,
           "transparency/wecc": 4.0, "transparency/wecc-closed-chain": 8.0,
           "haptic/simplified": 16.0, "haptic/wecc": 32.0,
           "haptic/wecc-closed-chain": 64.0}


def test_all_and_the_papers_protocol_alone(tmp_path):
    full, paper = protocol_config(), protocol_config(PAPER_CONDITIONS)
    assert (full.subjects, full.trials, full.duration) == (3, 3, 65.0)
    assert paper.conditions == PAPER_CONDITIONS
    assert dc.replace(paper, conditions=full.conditions) == full
    # one subject and trial of each (planning all 108 scenarios is slow);
    # x 9 for the protocol's 3 subjects x 3 trials
    one, p_one = (dc.replace(c, subjects=1, trials=1) for c in (full, paper))
    trials, p_trials = plan_trials(one, tmp_path), plan_trials(p_one, tmp_path)
    chirps, p_chirps = plan_friction(full), plan_friction(paper)
    # 7 conditions (the paper's 5 and the closed chain in both
    # experiments) and 2 legs x 4 amplitudes of chirps: 63 trials, 8 chirps
    assert (9 * len(trials), len(chirps)) == (63, 8)
    assert (9 * len(p_trials), len(p_chirps)) == (45, 8)
    assert {s.condition for s in p_trials} == set(PAPER_CONDITIONS)
    out = projected(trials, len(chirps), trial_s=TRIAL_S, chirp_s=0.5,
                    workers=2)
    # one trial of each condition: (1 + 2 + ... + 64) + 8 x 0.5
    assert out == {"serial_s": 127 + 4.0, "projected_s": (127 + 4.0) / 2,
                   "trials": 7, "chirps": 8}
    alone = projected(p_trials, len(p_chirps), trial_s=TRIAL_S, chirp_s=0.5,
                      workers=2)
    # without the closed chain's 8 and 64
    assert alone == {"serial_s": 127 - 8 - 64 + 4.0,
                     "projected_s": (127 - 8 - 64 + 4.0) / 2,
                     "trials": 5, "chirps": 8}
