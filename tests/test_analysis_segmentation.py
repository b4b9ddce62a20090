"""Gait segmentation from the vertical GRF (exo_drake.logs.segmentation)."""

import numpy as np
import pytest

from exo_drake.logs.segmentation import (SegmentationConfig, detect_events,
                                             hysteresis_contact, segment)
from exo_drake.logs.synthetic import synthetic_log


@pytest.mark.parametrize("smooth, noise", [(False, 0.0), (False, 3.0),
                                           (True, 0.0), (True, 3.0)])
def test_finds_every_heel_strike_and_toe_off_to_one_sample(smooth, noise):
    # 30 s at 333 Hz, 1.5 s steps: 10 heel strikes per leg, all known.
    # smooth=True starts the load at 0 N (no impact step), the hard case.
    log, truth = synthetic_log(duration=30.0, grf_noise_n=noise,
                               smooth_loading=smooth, seed=3)
    seg = segment(log, discard_s=0.0)
    for leg in ("left", "right"):
        ev = seg.events[leg]
        for name, found, true in (("heel strike", ev.heel_strikes,
                                   truth.heel_strikes[leg]),
                                  ("toe-off", ev.toe_offs, truth.toe_offs[leg])):
            assert found.size == true.size, (leg, name, found, true)
            assert np.max(np.abs(found - true)) <= 1, (leg, name, found - true)
    # Every complete heel-strike-to-heel-strike pair is a cycle: 9 per leg
    # for 10 heel strikes per leg.
    for leg in ("left", "right"):
        assert len(seg.cycles_of(leg)) == truth.heel_strikes[leg].size - 1


def test_cycles_phases_and_masks():
    log, truth = synthetic_log(duration=20.0)
    seg = segment(log, discard_s=0.0)
    c = seg.cycles_of("left")[0]
    # Stance is 60 % of the 1000-sample (3 s) cycle: 600 samples.
    assert c.end - c.start == truth.cycle_len == 1000
    assert c.toe_off - c.start == truth.stance_len == 600
    assert c.stance_fraction() == pytest.approx(0.6)
    st, sw = seg.stance_mask("left"), seg.swing_mask("left")
    assert not np.any(st & sw)
    # The masks cover exactly the valid cycles.
    total = sum(cc.end - cc.start for cc in seg.cycles_of("left"))
    assert st.sum() + sw.sum() == total
    # Opposite-leg heel strikes 1.5 s apart (the 40 bpm metronome step).
    assert np.allclose(seg.step_times(), 1.5, atol=0.004)


def test_discard_first_seconds():
    # Heel strikes of the left leg at 0.4 + 3k s; discarding 5 s drops the
    # cycles starting at 0.4 s and 3.4 s, keeping those from 6.4 s on.
    log, _ = synthetic_log(duration=20.0)
    seg = segment(log, discard_s=5.0)
    starts = [seg.t[c.start] for c in seg.cycles_of("left")]
    assert min(starts) == pytest.approx(6.4, abs=0.004)
    assert len(segment(log, discard_s=0.0).cycles_of("left")) - len(starts) == 2


def test_hysteresis_ignores_chatter_between_thresholds():
    # A force wandering between off (10) and on (20) N never switches.
    fz = np.r_[np.zeros(10), 25.0, np.full(20, 15.0), 5.0, np.full(10, 15.0)]
    c = hysteresis_contact(fz, on=20.0, off=10.0)
    assert not c[:10].any() and c[10:31].all() and not c[31:].any()


def test_short_blips_are_not_steps():
    # A 30 ms spike in swing (shorter than min_stance_s = 0.1 s) is no heel
    # strike; a 30 ms dropout in stance (shorter than min_swing_s) no toe-off.
    t = np.arange(1000) * 0.003
    fz = np.zeros(1000)
    fz[100:400] = 500.0
    fz[600:610] = 500.0          # spike
    fz[250:260] = 0.0            # dropout
    ev = detect_events(t, fz, on=40.0, off=20.0, onset_level=10.0)
    assert ev.heel_strikes.tolist() == [100]
    assert ev.toe_offs.tolist() == [400]


def test_contact_at_first_sample_is_not_a_heel_strike():
    t = np.arange(500) * 0.003
    fz = np.where(t < 0.5, 600.0, 0.0)
    ev = detect_events(t, fz, on=40.0, off=20.0, onset_level=10.0)
    assert ev.heel_strikes.size == 0
    assert ev.toe_offs.tolist() == [int(np.argmax(t >= 0.5))]


def test_bad_config_names_the_field():
    with pytest.raises(ValueError, match="off_fraction"):
        SegmentationConfig(on_fraction=0.05, off_fraction=0.06).validate()
    with pytest.raises(ValueError, match="off_threshold"):
        SegmentationConfig(on_threshold=10.0, off_threshold=20.0).validate()
