"""Per-cycle metrics, summarize() and the log schema (exo_drake.experiments)."""

import json

import numpy as np
import pandas as pd
import pytest

from exo_drake.logs.group_means import group_means
from exo_drake.logs.log_schema import (LogError, load_log, save_log,
                                           validate_log)
from exo_drake.logs.cycle_curves import cycle_curves, normalized_cycle
from exo_drake.logs.cycle_tables import (cycle_table, human_effort_table,
                                         window_table)
from exo_drake.logs.metrics import (QUANTITIES, add_control_law_floor,
                                    cycle_rows,
                                    joint_accelerations, summarize,
                                    virtual_masses)
from exo_drake.logs.segmentation import WINDOWS, segment
from exo_drake.logs.synthetic import Levels, synthetic_log
from exo_drake.config.params import ExoParams
from exo_drake.ports import GaitState

MASS = 80.0  # kg


@pytest.fixture(scope="module")
def synth():
    lv = Levels(tau_true={"hip": (8.0, 4.0), "knee": (6.0, 2.0)},
                est_error={"hip": (1.0, 0.5), "knee": (0.4, 0.2)},
                desired={"hip": (3.0, 1.0), "knee": (2.0, 0.5)},
                human={"hip": (30.0, 12.0), "knee": (20.0, 6.0)})
    return synthetic_log(duration=24.0, levels=lv, grf_noise_n=2.0, seed=1)


def test_cycle_table_recovers_known_phase_means(synth):
    log, truth = synth
    tab = cycle_table(log, MASS, discard_s=0.0)
    # 24 s with 3 s cycles: 7 complete cycles per leg, 2 joints, 3 phases.
    assert len(tab) == 2 * 7 * 2 * 3
    for j in ("hip", "knee"):
        for ph in ("stance", "swing", "whole"):
            sel = tab[(tab.joint == j) & (tab.phase == ph)]
            true = truth.phase_mean("tau_true", j, ph) / MASS
            err = truth.phase_mean("est_error", j, ph) / MASS
            des = truth.phase_mean("desired", j, ph) / MASS
            # Synthetic signals have mean |.| exactly equal to their level.
            assert sel.tau_true.to_numpy() == pytest.approx(true, rel=1e-9)
            assert sel.est_error.to_numpy() == pytest.approx(err, rel=1e-9)
            # Estimate = truth + error with the same sign.
            assert sel.tau_est.to_numpy() == pytest.approx(true + err, rel=1e-9)
            # Desired has the opposite sign: |true - desired| = true + desired.
            assert sel.tracking_error.to_numpy() == pytest.approx(true + des, rel=1e-9)
            assert sel.desired.to_numpy() == pytest.approx(des, rel=1e-9)
    # Hip stance in Nm/kg: 8 Nm / 80 kg = 0.1.
    st = tab[(tab.joint == "hip") & (tab.phase == "stance")]
    assert st.tau_true.iloc[0] == pytest.approx(0.1)
    # Both legs are present and pooled.
    assert set(tab.leg) == {"left", "right"}


def test_human_effort_and_motor(synth):
    log, truth = synth
    eff = human_effort_table(log, discard_s=0.0)
    assert set(eff.joint) == {"hip", "knee", "ankle"}
    hip_st = eff[(eff.joint == "hip") & (eff.phase == "stance")].effort
    assert hip_st.to_numpy() == pytest.approx(30.0, rel=1e-9)
    # Ankle uses the knee's level in the synthetic log.
    ank_w = eff[(eff.joint == "ankle") & (eff.phase == "whole")].effort
    assert ank_w.to_numpy() == pytest.approx(truth.phase_mean("human", "knee", "whole"))
    tab = cycle_table(log, MASS, discard_s=0.0)
    # motor = 2 x truth, in Nm (not per kg): hip stance 16 Nm.
    m = tab[(tab.joint == "hip") & (tab.phase == "stance")].motor
    assert m.to_numpy() == pytest.approx(16.0, rel=1e-9)


def test_hip_power_sign_and_value():
    # Constant τ = +2 Nm at the hip with q̇ = +0.5 rad/s: the user does
    # +1 W of work on the exo (resistance, Fig. 9), 1/50 W/kg at 50 kg.
    log, _ = synthetic_log(duration=12.0)
    log["tau_int_true"][:, 1] = 2.0
    log["tau_int_true"][:, 3] = -2.0
    log["v"][:, 1] = 0.5
    log["v"][:, 3] = 0.5
    tab = cycle_table(log, 50.0, discard_s=0.0)
    p = tab[(tab.joint == "hip")]
    assert p[p.leg == "left"].power.to_numpy() == pytest.approx(0.02)
    assert p[p.leg == "right"].power.to_numpy() == pytest.approx(-0.02)


def test_summarize_schema_and_values(synth):
    log, truth = synth
    s = summarize(log, MASS)  # 24 s >= 10 s: first 5 s discarded
    # Issue 4's two blocks, and (issue 11) the paper's basis -- null here:
    # the synthetic log has no whole-body estimate -- and the floor.
    # Issue 26: felt torque, the person's net force and the windows --
    # null here: the synthetic log has no felt torque and no net force.
    assert set(s) == {"interaction_torque_nm_per_kg", "estimator_error_nm_per_kg",
                      "paper_basis_nm_per_kg", "control_law_floor_nm_per_kg",
                      "floor_ratio", "estimator_error_inertia_nm_per_kg",
                      "felt_nm_per_kg", "person_net_force_n_per_kg",
                      "windows_nm_per_kg"}
    assert s["felt_nm_per_kg"]["hip"]["stance"] is None
    assert s["person_net_force_n_per_kg"]["single_stance"] == {
        "horizontal": None, "vertical": None}
    assert set(s["windows_nm_per_kg"]["knee"]) == set(WINDOWS)
    assert s["estimator_error_inertia_nm_per_kg"]["hip"]["swing"] == {
        "none": None, "measured": None}
    assert s["paper_basis_nm_per_kg"]["hip"]["stance"] is None
    assert s["control_law_floor_nm_per_kg"]["knee"]["swing"] > 0.0
    for j in ("hip", "knee"):
        for ph in ("stance", "swing", "whole"):
            e = s["interaction_torque_nm_per_kg"][j][ph]
            assert set(e) == {"true", "estimated"}
            assert e["true"] == pytest.approx(truth.phase_mean("tau_true", j, ph) / MASS)
            assert e["estimated"] == pytest.approx(
                (truth.phase_mean("tau_true", j, ph)
                 + truth.phase_mean("est_error", j, ph)) / MASS)
            assert s["estimator_error_nm_per_kg"][j][ph] == pytest.approx(
                truth.phase_mean("est_error", j, ph) / MASS)
    json.dumps(s, allow_nan=False)  # plain JSON
    ex = summarize(log, MASS, extra=True)
    # Heel strikes at 0.4 + 3k (left), 1.9 + 3k (right); cycles must start
    # at >= 5 s and end by 24 s: left 6.4..18.4 (5), right 7.9..19.9 (5).
    assert ex["n_cycles"] == 10 and ex["averaging"] == "cycles"


def test_summarize_short_run_falls_back_to_sample_means():
    # 2.5 s: no complete 3 s cycle; stance/swing from the contact masks.
    log, truth = synthetic_log(duration=2.5)
    s = summarize(log, MASS, extra=True)
    assert s["averaging"] == "samples" and s["n_cycles"] == 0
    hip_st = s["interaction_torque_nm_per_kg"]["hip"]["stance"]["true"]
    # Samples of whole stance phases and of partial ones: the level is
    # still 8 Nm (default Levels) to within the partial-phase ripple.
    assert hip_st == pytest.approx(8.0 / MASS, rel=0.1)


def test_curves_are_time_normalised(synth):
    log, truth = synth
    seg = segment(log, discard_s=0.0)
    curves, fr = cycle_curves(log, seg, "q", "hip")
    assert curves.shape == (14, 101)
    assert fr == pytest.approx(0.6)
    # q_hip = 0.1 + 0.35 cos(2π phase): 0.45 at heel strike, -0.25 at 50 %,
    # averaged over 1 % bins (binned_cycle): the cosine's part times
    # sinc(0.01) = 0.99984.
    k = 0.35 * np.sinc(0.01)
    assert curves[:, 0] == pytest.approx(0.1 + k, abs=1e-5)
    assert curves[:, 50] == pytest.approx(0.1 - k, abs=1e-4)
    c = seg.cycles[0]
    x = np.arange(len(log["t"]), dtype=float)
    # A ramp maps linearly onto 0..100 %.
    assert normalized_cycle(x, c)[[0, 100]] == pytest.approx([c.start, c.end])


def test_log_validation_and_roundtrip(tmp_path, synth):
    log, _ = synth
    p = save_log(tmp_path / "log.npz", log)
    back = load_log(p)
    assert np.array_equal(back["q"], log["q"])
    bad = dict(log)
    del bad["alpha"]
    with pytest.raises(LogError, match="alpha"):
        validate_log(bad)
    bad = dict(log, q=log["q"][:, :4])
    with pytest.raises(LogError, match="'q'"):
        validate_log(bad)
    bad = dict(log, tau_int_true=log["tau_int_true"].copy())
    bad["tau_int_true"][10, 2] = np.nan
    with pytest.raises(LogError, match="sample 10"):
        validate_log(bad)
    bad = dict(log, t=log["t"][::-1].copy())
    with pytest.raises(LogError, match="increasing"):
        validate_log(bad)
    bad = dict(log, human_joint_torque=np.zeros((len(log["t"]), 5)))
    with pytest.raises(LogError, match="4 or 6"):
        validate_log(bad)
    # NaN is allowed in optional "not available" keys.
    ok = dict(log, tau_int_estimate_gamma0=np.full((len(log["t"]), 5), np.nan))
    validate_log(ok)


def test_bad_body_mass():
    log, _ = synthetic_log(duration=8.0)
    with pytest.raises(ValueError, match="body_mass"):
        summarize(log, 0.0)


def test_joint_accelerations_of_a_1_hz_sine():
    """q̇ = A ω cos ωt (1 Hz, 2 rad/s amplitude, 3 ms samples) -> q̈ = -A ω²
    sin ωt: the 10 Hz zero-phase 4th-order low-pass passes 1 Hz at
    1/sqrt(1 + 0.1^8) (no phase), the central difference errs by
    (ωΔt)²/6 = 6e-5; a 40 Hz ripple of 1 rad/s (q̈ 250 rad/s²) is cut by
    1/sqrt(1 + 4^8) = 0.0039 to about 1 rad/s²."""
    t = np.arange(0.0, 6.0, 0.003)
    w = 2.0 * np.pi
    v = np.column_stack([2.0 * np.cos(w * t),
                         2.0 * np.cos(w * t) + np.cos(2 * np.pi * 40 * t)])
    a = joint_accelerations(t, v)
    want = -2.0 * w * np.sin(w * t)            # 12.6 rad/s² amplitude
    mid = slice(300, -300)                     # away from the filter's edges
    assert np.max(np.abs(a[mid, 0] - want[mid])) < 0.01
    assert np.max(np.abs(a[mid, 1] - want[mid])) < 1.5


def test_virtual_masses_follow_the_gait_state():
    """Table IV masses by state: single stance in left/right stance, double
    stance in double stance and flight (the QP's rule, eq. 21)."""
    p = ExoParams()
    gs = np.array([GaitState.LEFT_STANCE, GaitState.DOUBLE_STANCE,
                   GaitState.RIGHT_STANCE, GaitState.FLIGHT], dtype=float)
    m = virtual_masses(gs, p)
    s, d = p.virtual_mass_single, p.virtual_mass_double
    assert m.shape == (4, 5)
    np.testing.assert_allclose(m[0], [s.backpack, s.thigh, s.shank, s.thigh, s.shank])
    np.testing.assert_allclose(m[2], m[0])
    np.testing.assert_allclose(m[1], [d.backpack, d.thigh, d.shank, d.thigh, d.shank])
    np.testing.assert_allclose(m[3], m[1])


def test_control_law_floor_is_virtual_mass_times_acceleration():
    """A steady 1 Hz swing of every joint (q̇ amplitude 1 rad/s, q̈ 2π
    rad/s²) in single stance: the floor is m_virt(single) · 2π |sin|, so
    its mean over whole periods is m_virt · 2π · 2/π = 4 m_virt [Nm]."""
    t = np.arange(0.0, 8.0, 0.003)
    v = np.tile(np.cos(2.0 * np.pi * t)[:, None], (1, 5))
    log = {"t": t, "v": v,
           "gait_state": np.full(t.shape, float(GaitState.LEFT_STANCE))}
    p = ExoParams()
    floor = add_control_law_floor(log, p)["control_law_floor"]
    mid = (t > 1.0) & (t < 7.0)                # six whole periods
    s = p.virtual_mass_single
    want = 4.0 * np.array([s.backpack, s.thigh, s.shank, s.thigh, s.shank])
    np.testing.assert_allclose(floor[mid].mean(axis=0), want, rtol=2e-3)


def _same(a: float, b: float) -> bool:
    return (a == b) or (np.isnan(a) and np.isnan(b))


def test_group_means_are_pandas_groupby_means_bit_for_bit(synth):
    """summarize() averages the cycle rows without pandas (a trial process
    does not load it): the numbers must be exactly pandas' groupby means,
    which metrics.json had before. Kahan's summation differs from NumPy's
    pairwise sum in the last bits, so this compares with ==: on random
    values of very different magnitudes with NaN (skipped) and infinities
    (the compensation reset), and on a log's cycle rows."""
    rng = np.random.default_rng(3)
    n = 400
    vals = rng.normal(size=(n, 3)) * 10.0 ** rng.integers(-8, 9, size=(n, 3))
    vals[rng.random((n, 3)) < 0.1] = np.nan
    vals[5, 0], vals[17, 1], vals[40, 1] = np.inf, -np.inf, np.inf
    vals[:, 2][np.arange(n) % 7 == 3] = np.nan
    frame = pd.DataFrame(vals, columns=["a", "b", "c"])
    frame["g"] = rng.integers(0, 7, size=n)
    frame["h"] = np.where(rng.random(n) < 0.5, "x", "y")
    frame.loc[frame.g == 6, "c"] = np.nan           # a group of NaN only
    ref = frame.groupby(["g", "h"])[["a", "b", "c"]].mean()
    ours = group_means(frame.to_dict("records"), ("g", "h"), ("a", "b", "c"))
    assert set(ours) == set(ref.index)
    for key, row in ref.iterrows():
        for col in ("a", "b", "c"):
            assert _same(ours[key][col], row[col]), (key, col)
    # At least one group where NumPy's mean differs: the test can fail.
    assert any(not _same(ours[k]["a"], np.nanmean(frame[(frame.g == k[0])
               & (frame.h == k[1])]["a"].to_numpy())) for k in ours)
    log, _ = synth
    rows = cycle_rows(log, MASS, discard_s=0.0)
    ref = cycle_table(log, MASS, discard_s=0.0).groupby(
        ["joint", "phase"])[list(QUANTITIES)].mean()
    ours = group_means(rows, ("joint", "phase"), QUANTITIES)
    for key, row in ref.iterrows():
        for col in QUANTITIES:
            assert _same(ours[key][col], row[col]), (key, col)


def test_windows_split_stance_by_the_other_foot():
    """Synthetic gait (noiseless): 1000-sample cycles, 600 of stance, the
    right leg half a cycle (500 samples) after the left. The right foot is
    down until 100 samples after the left heel strike and again from 500:
    initial double stance 100 samples, single stance 400, terminal double
    stance 100, swing 400 -- for each leg."""
    log, truth = synthetic_log(duration=24.0)
    seg = segment(log, discard_s=0.0)
    for c in seg.cycles:
        w = seg.windows(c)
        assert list(w) == list(WINDOWS)
        n = {k: v.stop - v.start for k, v in w.items()}
        assert n == {"initial_double_stance": 100, "single_stance": 400,
                     "terminal_double_stance": 100, "swing": 400}
        assert w["initial_double_stance"].start == c.start
        assert w["terminal_double_stance"].stop == c.toe_off


def test_window_table_and_summary_of_felt_torque_and_net_force():
    """Felt hip torque 2 Nm in the left leg's single stance and 6 Nm
    elsewhere; the person's net force on the exo (−4, +9) N everywhere:
    at 50 kg the left hip's single stance reads 0.04 Nm/kg felt, its other
    windows 0.12, the net force 0.08 / 0.18 N/kg in every window, and the
    stance phase (100 + 400 + 100 samples) (6·200 + 2·400)/600/50."""
    log, truth = synthetic_log(duration=24.0)
    n = len(log["t"])
    seg = segment(log, discard_s=0.0)
    felt = np.full((n, 5), 6.0)
    for c in seg.cycles_of("left"):
        felt[seg.windows(c)["single_stance"], 1] = 2.0
    log["tau_int_joint_true"] = felt
    fly = np.zeros((n, 7))
    fly[:, 0], fly[:, 1] = -4.0, 9.0
    fly[:, 2:] = felt
    log["tau_int_fly_true"] = fly
    tab = window_table(log, 50.0, seg)
    left_hip = tab[(tab.leg == "left") & (tab.joint == "hip")]
    for w in WINDOWS:
        x = left_hip[left_hip.window == w]
        assert x.felt.to_numpy() == pytest.approx(
            0.04 if w == "single_stance" else 0.12)
        assert x.force_x.to_numpy() == pytest.approx(0.08)
        assert x.force_z.to_numpy() == pytest.approx(0.18)
    s = summarize(log, 50.0, discard_s=0.0)
    # Pooled over both legs: the right hip feels 6 Nm in every window.
    assert s["windows_nm_per_kg"]["hip"]["single_stance"]["felt"] == \
        pytest.approx(0.5 * (0.04 + 0.12))
    assert s["felt_nm_per_kg"]["hip"]["stance"] == pytest.approx(
        0.5 * ((6.0 * 200 + 2.0 * 400) / 600 / 50 + 0.12))
    assert s["felt_nm_per_kg"]["knee"]["swing"] == pytest.approx(0.12)
    assert s["person_net_force_n_per_kg"]["terminal_double_stance"] == {
        "horizontal": pytest.approx(0.08), "vertical": pytest.approx(0.18)}
    assert s["person_net_force_n_per_kg"]["stance"]["vertical"] == \
        pytest.approx(0.18)
