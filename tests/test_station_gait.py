"""The person's reference gait and feed-forward (no simulation).

The reference is the smooth gait nearest the slow-walking data of
Moissenet, Leboeuf & Armand 2019 (models/gait_reference.yaml) whose stance
footplates stay put, at the paper's 1.1 km/h and 1.5 s step (Section IV-A).
The numbers checked are the data's own features at about 0.3 m/s (its
measured cycles at 0.26-0.36 m/s: toe-off 74.8 +- 4.7 % of the cycle, the
swing knee peaking at 45.4 +- 7.5 deg at 77.9 +- 4.5 %, no loading-response
knee flexion; the regression curves: hip range 29.6 deg, peak extension at
59 %, knee 37.6 deg at 70 %) and the X2's limits.
"""

import dataclasses as dc

import numpy as np
import pytest

import exo_drake.station.gait_reference as gr
from exo_drake.config.params import load_params
from exo_drake.config.scenario import load_scenario
from exo_drake.logs.gait_features import gait_features
from exo_drake.station import gait_fit
from exo_drake.station.anthropometry import make_anthropometry
from exo_drake.station.gait_design import GaitError, fourier, load_gait_design
from exo_drake.station.gait_fit import rot as _rot
from exo_drake.station.gait_reference import GaitReference
from exo_drake.station.assembly import fit_params
from exo_drake.station.person import design_feedforward, load_shares

V = 1.1 / 3.6
PLATE = load_params().geometry.footplate_thickness


@pytest.fixture(scope="module")
def gait():
    a = make_anthropometry(71.6, 1.74)
    return a, GaitReference(a, load_gait_design(), speed=V, step_time=1.5,
                            sole_offset=PLATE, toe_forward=a.toe_forward)


def _plate_points(a, g, q):
    """Heel and toe of the left footplate's underside in the world from the
    reference joint angles (planar forward kinematics written out here)."""
    th = q[:, 2] + q[:, 3]
    sh = th + q[:, 4]
    ft = sh + q[:, 5]
    hip = q[:, :2]
    knee = hip + a.thigh.length * np.stack([np.sin(th), -np.cos(th)], -1)
    ankle = knee + a.shank.length * np.stack([np.sin(sh), -np.cos(sh)], -1)
    heel = ankle + _rot(ft, np.array([-a.heel_back, -g.ankle_height]))
    toe = ankle + _rot(ft, np.array([g.toe_forward, -g.ankle_height]))
    return heel, toe


def _left(g):
    """Left hip, knee (flexion positive) [deg] in cycle order, the phase."""
    phi = g.legs[0].phase
    o = np.argsort(phi)
    deg = np.degrees(g.q_samples[o])
    return phi[o], deg[:, 3], -deg[:, 4], o


def test_stance_pivots_stay_put(gait):
    a, g = gait
    heel, toe = _plate_points(a, g, g.q_samples)
    phi = g.legs[0].phase
    # The rockers (gait_reference.py): heel fixed from heel strike to heel
    # off, toe fixed from foot flat to toe-off; the fit leaves under 2 mm.
    on_heel = (phi > 0.005) & (phi < g.heel_off_fraction - 0.01)
    on_toe = (phi > g.foot_flat_fraction + 0.01) & (phi < g.stance_fraction - 0.005)
    assert g.stance_slip < 2e-3
    assert np.ptp(heel[on_heel, 0]) < 3e-3 and np.max(np.abs(heel[on_heel, 1])) < 3e-3
    assert np.ptp(toe[on_toe, 0]) < 3e-3 and np.max(np.abs(toe[on_toe, 1])) < 3e-3
    # One stride on: the next heel strike is v x 3 s = 0.917 m ahead.
    assert g.speed * g.period == pytest.approx(0.917, abs=0.001)


def test_reference_follows_the_slow_walking_data(gait):
    _, g = gait
    phi, hip, knee, _ = _left(g)
    shape = g.design.shapes[0]
    assert g.froude == pytest.approx(0.10, abs=0.005)   # the data's slowest
    # Shapes: the hip (relative to the upright trunk) differs from the
    # data's (relative to the pelvis) by the pelvis tilt plus the small
    # corrections that keep the feet put and lengthen the step from the
    # data's 0.43 m to 0.46 m; RMS within a few degrees.
    hip_d = fourier(shape.hip, phi) - np.degrees(g.pelvis_tilt)
    knee_d = np.maximum(fourier(shape.knee, phi), g.design.min_knee_flexion_deg)
    assert np.sqrt(np.mean((hip - hip_d) ** 2)) < 4.0
    assert np.sqrt(np.mean((knee - knee_d) ** 2)) < 3.0


def _features(g):
    phi, hip, knee, o = _left(g)
    sw = phi >= g.stance_fraction
    v, a = g.v_samples[o], g.vdot_samples[o]
    return gait_features(
        phi, hip, knee, g.stance_fraction,
        peak_speed={"hip": np.max(np.abs(v[:, 3])), "knee": np.max(np.abs(v[:, 4])),
                    "ankle": np.max(np.abs(v[:, 5]))},
        swing_hip_acc=np.mean(np.abs(a[sw, 3])))


def test_slow_walking_features(gait):
    """Issue 11's targets where the data set shares them; measured on the
    reference: toe-off 71 %, hip flexion from 59 %, range 33.9 deg,
    retraction 2.3 deg, knee 42.4 deg at toe-off, swing peak 47.5 deg at
    75.4 %, loading flexion 3.3 deg, peak speed 2.12 rad/s (ankle), swing
    hip |q̈| 1.7 rad/s²."""
    _, g = gait
    f = _features(g)
    # Toe-off: the data's push-off ends at 71 % (its measured toe-off at
    # 0.26-0.36 m/s: 74.8 +- 4.7 %; the 63-68 % is faster walking).
    assert 0.68 <= f.stance_fraction <= 0.78
    # Hip flexion begins (peak extension) by 62 % (data: 59 %); range
    # 28-40 deg (data 29.6 for a 0.43 m step; here 0.46 m); terminal-swing
    # retraction at most 3 deg (data 1.9).
    assert f.hip_flexion_onset <= 0.62
    assert 28.0 <= f.hip_range_deg <= 40.0
    assert f.hip_retraction_deg <= 3.0
    # Knee 30-45 deg at toe-off (data 37.6 at 70 %); swing peak 40-55 deg
    # at 70-78 % (data 46 at 75 %); no loading-response flexion beyond a
    # few degrees (data: under 3 deg at this speed overground; the issue's
    # 10-20 deg is normal-speed walking).
    assert 30.0 <= f.knee_at_toe_off_deg <= 45.0
    assert 40.0 <= f.swing_knee_peak_deg <= 55.0
    assert 0.70 <= f.swing_knee_peak_at <= 0.78
    assert f.loading_knee_flexion_deg <= 8.0
    # At most 2.2 rad/s at every joint (the data's own peak: 2.06, knee).
    assert max(f.peak_speed.values()) <= 2.2
    assert f.swing_hip_acc <= 3.5


def test_swing_clears_the_ground_and_respects_x2_limits(gait):
    a, g = gait
    heel, toe = _plate_points(a, g, g.q_samples)
    phi = g.legs[0].phase
    s = (phi - g.stance_fraction) / (1 - g.stance_fraction)
    mid = (s > 0.15) & (s < 0.85)
    clear = g.design.swing_clearance
    assert np.min(np.minimum(heel[mid, 1], toe[mid, 1])) > clear - 1.5e-3
    # Joint speeds at most 2.2 rad/s at every joint, well under the X2's
    # 3.0 rad/s (eq. 27): the data's own peak at this cadence is 2.06
    # rad/s (the knee), the adapted gait's 1.97 (knee), 1.93 (ankle); the
    # mean swing-hip |q̈| under 3.5 rad/s² (data: 1.7; here 1.6).
    assert np.max(np.abs(g.v_samples[:, 3:])) <= 2.2
    sw = phi >= g.stance_fraction
    assert np.mean(np.abs(g.vdot_samples[sw, 3])) < 3.5
    # The X2's joint ranges: hip -40..120 deg, knee -120..0 deg.
    deg = np.degrees(g.q_samples)
    assert -40 < deg[:, 3].min() and deg[:, 3].max() < 120
    assert deg[:, 4].max() <= -g.design.min_knee_flexion_deg + 0.5


def test_reference_is_periodic(gait):
    _, g = gait
    for t in (0.2, 1.1, 2.7):
        q0, v0, _ = g.evaluate(t)
        q1, v1, _ = g.evaluate(t + g.period)
        np.testing.assert_allclose(q1 - q0, [V * g.period] + [0] * 8, atol=1e-9)
        np.testing.assert_allclose(v1, v0, atol=1e-9)
    # Right leg = left leg half a stride later.
    q, _, _ = g.evaluate(0.4)
    qr, _, _ = g.evaluate(0.4 + g.step_time)
    np.testing.assert_allclose(qr[6:9], q[3:6], atol=1e-6)


def test_feedforward_carries_the_designed_weight(gait):
    a, g = gait
    ff = design_feedforward(g, a, hip_width=0.4, rail_weight_support=0.1)
    shares = load_shares(g)
    np.testing.assert_allclose(shares.sum(axis=1), 1.0)
    # Feet carry 90% of body weight on average (rails 10%).
    fz = ff.grf[:, :, 1].sum(axis=1)
    assert np.mean(fz) == pytest.approx(0.9 * a.total_mass * 9.81, rel=0.01)
    # The pelvis-z "rail" feed-forward is the other 10%.
    assert np.mean(ff.tau[:, 1]) == pytest.approx(0.1 * a.total_mass * 9.81,
                                                  rel=0.05)
    # Push-off: a plantar-flexing ankle torque near 1 Nm/kg in late stance.
    assert -1.6 * 71.6 < ff.tau[:, 5].min() < -0.6 * 71.6


def test_other_speeds_interpolate_the_data():
    a = make_anthropometry(71.6, 1.74)
    g = GaitReference(a, load_gait_design(), speed=2.5 / 3.6, step_time=0.8,
                      sole_offset=PLATE, toe_forward=a.toe_forward)
    assert g.froude_in_range and 0.2 < g.froude < 0.25
    assert g.stance_slip < 5e-3
    # Faster: a shorter stance share than at 1.1 km/h (data 65.6 % at 0.9 m/s).
    assert 0.6 <= g.stance_fraction < 0.71


def test_bad_designs_are_rejected():
    a = make_anthropometry(71.6, 1.74)
    with pytest.raises(GaitError, match="speed_kmh/step_time"):
        GaitReference(a, load_gait_design(), speed=3.5 / 3.6, step_time=3.0)
    with pytest.raises(GaitError, match="foot_flat_band_deg"):
        GaitReference(a, dc.replace(load_gait_design(), foot_flat_band_deg=20),
                      speed=V, step_time=1.5)
    with pytest.raises(GaitError, match="shapes"):
        GaitReference(a, dc.replace(load_gait_design(), shapes=[]),
                      speed=V, step_time=1.5)


# -- the walk fit (exo_drake.station.gait_fit) ------------------------------------
def _subject_reference(subject, monkeypatch):
    """The reference make_station builds for ``subject`` at the default
    speed and step time, and the fit problem it solved."""
    seen = {}
    real = gr.solve

    def spy(problem, key):
        seen["problem"], seen["key"] = problem, key
        return real(problem, key)
    monkeypatch.setattr(gr, "solve", spy)
    sc = load_scenario(None, [f"subject={subject}"])
    sub = sc.subject
    anthro = make_anthropometry(sub.body_mass, sub.height,
                                thigh_length=sub.thigh_length,
                                shank_length=sub.shank_length)
    params = fit_params(load_params(), anthro)
    ref = GaitReference(anthro, load_gait_design(), speed=sc.speed,
                        step_time=sc.step_time,
                        sole_offset=params.geometry.footplate_thickness,
                        toe_forward=params.geometry.toe_forward)
    return ref, seen["problem"], seen["key"]


@pytest.mark.parametrize("subject", ["mean", "light", "heavy"])
def test_the_cached_walk_fits_are_the_optimum_within_the_fits_tolerance(
        subject, monkeypatch):
    """The shipped subjects' references come from models/gait_fits.yaml
    (the Levenberg-Marquardt solutions the scipy fit replaced, so their
    simulations reproduce exactly); each is the fit's optimum within its
    tolerance: a fresh scipy fit's cost is lower by less than 1e-12
    relative (measured 2.4e-13 to 4.6e-13), its parameters within 1e-7
    (measured 1.7e-8 to 3.7e-8) and the reference's samples within 1e-6
    rad or m (measured 9e-8 to 1.8e-7), the stance slip within 1 um."""
    ref, problem, key = _subject_reference(subject, monkeypatch)
    cached = gait_fit.cached_fits()[key]
    x, ok = gait_fit.fit(problem)
    assert ok
    c_fit, c_cached = problem.cost(x), problem.cost(cached)
    assert 0.0 <= (c_cached - c_fit) / c_fit < 1e-12
    assert np.max(np.abs(x - cached)) < 1e-7
    monkeypatch.setattr(gait_fit, "cached_fits", lambda: {})
    fresh, _, _ = _subject_reference(subject, monkeypatch)
    assert np.max(np.abs(fresh.q_samples - ref.q_samples)) < 1e-6
    assert abs(fresh.stance_slip - ref.stance_slip) < 1e-6
    assert (fresh.stance_fraction, fresh.foot_flat_fraction,
            fresh.heel_off_fraction, fresh.pelvis_tilt) == (
        ref.stance_fraction, ref.foot_flat_fraction, ref.heel_off_fraction,
        ref.pelvis_tilt)


def test_the_fit_key_holds_every_input():
    d = load_gait_design()
    a = make_anthropometry(71.6, 1.74)
    base = gait_fit.fit_key(d, a, 0.3, 1.5, 0.1, 0.2)
    assert base == gait_fit.fit_key(d, a, 0.3, 1.5, 0.1, 0.2)
    for other in (gait_fit.fit_key(d, a, 0.3, 1.5000000000000002, 0.1, 0.2),
                  gait_fit.fit_key(d, make_anthropometry(71.7, 1.74), 0.3,
                                   1.5, 0.1, 0.2),
                  gait_fit.fit_key(dc.replace(d, swing_clearance=0.006), a,
                                   0.3, 1.5, 0.1, 0.2)):
        assert other != base
