"""Ground truth and the strain gauge against hand calculations.

1. For one posture with the exo displaced from the person (every cuff
   stretched), the cuff wrenches follow the bushing law by hand
   (f = -k d, moment = -k_t Δφ at rest), and ``tau_int_*`` equal those
   wrenches and a shoe wrench mapped by hand with moment arms (cuffs.py /
   docs definition): the left footplate on the ground (its strap and shoe
   left out), the right one in the air (both in).
2. In a run with the rigid drive and a constant command, the strain gauge
   reads the link-side torque u − τ_fric − I_r q̈ of each plant step, and
   the reported reading is that value quantised to 0.3 / 0.1 Nm (the
   compliant drive: tests/test_station_drive.py).
"""

import numpy as np
import pytest

from _station_sim import run_station
from exo_drake.config.params import JOINT_NAMES
from exo_drake.ports import block_slices
from exo_drake.station.cuffs import CUFF_NAMES
from exo_drake.station.truth_kernels import TRUTH_PORTS, TRUTH_SIZE
from exo_drake.config.scenario import load_scenario
from exo_drake.station.station import make_station


def m_y(r, f):
    """Moment about world -y of force (fx, fz) at arm (rx, rz)."""
    return r[0] * f[1] - r[1] * f[0]


@pytest.fixture(scope="module")
def posture():
    station = make_station(load_scenario(None, ["drive=no-drive"]))
    plant = station.plant
    root = station.diagram.CreateDefaultContext()
    station.set_initial_state(root, t=0.8)  # left single stance
    ctx = plant.GetMyMutableContextFromRoot(root)
    exo = station.exo
    # Displace the exo from the person: translation, pitch and joints.
    exo.planar.set_translation(ctx, exo.planar.get_translation(ctx)
                               + [0.012, -0.006])
    exo.planar.set_rotation(ctx, exo.planar.get_rotation(ctx) + 0.03)
    for name, d in zip(JOINT_NAMES + ("left_ankle", "right_ankle"),
                       (0.05, -0.04, -0.03, 0.06, 0.02, -0.05)):
        exo.joints[name].set_angle(ctx, exo.joints[name].get_angle(ctx) + d)
    plant.SetVelocities(ctx, np.zeros(plant.num_velocities()))
    truth = station.truth
    # Left footplate on the ground (300 N), right one lifted (10 N < 20 N):
    # alpha = 300 / 310.
    grf = np.array([10.0, 300.0, -1.0, 10.0])
    # Shoe wrenches [Fx, Fz, My about the world origin] on the plates.
    shoe = np.array([15.0, -250.0, 40.0, 8.0, -30.0, 6.0])
    out = truth.evaluate(plant.GetPositionsAndVelocities(ctx), grf, shoe)
    return station, ctx, out, shoe


def _xz(plant, ctx, frame):
    p = frame.CalcPoseInWorld(ctx).translation()
    return np.array([p[0], p[2]])


def _pitch(frame, ctx):
    R = frame.CalcRotationMatrixInWorld(ctx).matrix()
    return np.arctan2(R[0, 2], R[0, 0]) * -1.0  # rotation about -y


def test_cuff_wrenches_follow_the_bushing_law(posture):
    station, ctx, out, _ = posture
    plant, sc = station.plant, station.scenario.cuffs
    w = out["wrench"].reshape(7, 3)
    opts = {"trunk_brace": sc.trunk_brace, "thigh": sc.thigh,
            "shank": sc.shank, "foot_strap": sc.foot_strap}
    for i, name in enumerate(CUFF_NAMES):
        h = station.cuffs[name]
        opt = opts[name if name == "trunk_brace" else name.split("_", 1)[1]]
        d = _xz(plant, ctx, h.exo_frame) - _xz(plant, ctx, h.person_frame)
        dphi = _pitch(h.exo_frame, ctx) - _pitch(h.person_frame, ctx)
        assert np.linalg.norm(d) > 1e-3  # the posture stretches every cuff
        # At rest: f = -k d on the exo, moment = -k_t Δφ (isotropic bushing).
        np.testing.assert_allclose(w[i, :2], -opt.stiffness * d, rtol=1e-6,
                                   atol=1e-6)
        np.testing.assert_allclose(w[i, 2], -opt.torsional_stiffness * dphi,
                                   rtol=1e-4, atol=1e-6)


def test_truth_equals_hand_mapped_cuff_wrenches(posture):
    station, ctx, out, shoe = posture
    plant, exo = station.plant, station.exo
    w = {n: out["wrench"].reshape(7, 3)[i] for i, n in enumerate(CUFF_NAMES)}
    p = {n: _xz(plant, ctx, station.cuffs[n].exo_frame) for n in CUFF_NAMES}
    # The shoes' wrenches act at the world origin; the grounded left
    # footplate's human wrenches (strap, shoe) go to the ground.
    for k, s_ in enumerate(("left", "right")):
        w[f"{s_}_shoe"] = shoe[3 * k:3 * k + 3]
        p[f"{s_}_shoe"] = np.zeros(2)
    w["left_foot_strap"] = np.zeros(3)
    w["left_shoe"] = np.zeros(3)
    names_all = list(CUFF_NAMES) + ["left_shoe", "right_shoe"]
    hip = _xz(plant, ctx, exo.bodies["backpack"].body_frame())
    knee = {s: _xz(plant, ctx, exo.bodies[f"{s}_shank"].body_frame())
            for s in ("left", "right")}
    ankle = {s: _xz(plant, ctx, exo.bodies[f"{s}_foot"].body_frame())
             for s in ("left", "right")}

    def moment(names, about):
        return sum(m_y(p[n] - about, w[n][:2]) + w[n][2] for n in names)

    def leg(s, part):
        return {"thigh": [f"{s}_thigh", f"{s}_shank", f"{s}_foot_strap",
                          f"{s}_shoe"],
                "shank": [f"{s}_shank", f"{s}_foot_strap", f"{s}_shoe"]}[part]

    # Felt at the joints: moments about each joint of the distal cuffs.
    joint = [moment(names_all, hip),
             moment(leg("left", "thigh"), hip), moment(leg("left", "shank"),
                                                       knee["left"]),
             moment(leg("right", "thigh"), hip), moment(leg("right", "shank"),
                                                        knee["right"])]
    np.testing.assert_allclose(out["joint"], joint, atol=1e-9)
    np.testing.assert_allclose(out["fly"][:2], sum(w[n][:2] for n in names_all),
                               atol=1e-9)

    # Stance (eq. 1 coordinates), side ankle hinged, its foot strap on the
    # ground: θ0 turns everything about the ankle; the stance hip turns the
    # stance thigh+shank about the ankle and carries the rest with the hip;
    # the stance knee turns the shank about the ankle and carries the rest
    # with the knee; swing entries are the felt ones.
    def stance(s):
        o = "right" if s == "left" else "left"
        names = [n for n in names_all
                 if n not in (f"{s}_foot_strap", f"{s}_shoe")]
        a = ankle[s]
        rest_h = [n for n in names if n not in (f"{s}_thigh", f"{s}_shank")]
        rest_k = [n for n in names if n != f"{s}_shank"]
        f_rest_h = sum(w[n][:2] for n in rest_h)
        f_rest_k = sum(w[n][:2] for n in rest_k)
        th0 = moment(names, a)
        h_ = moment([f"{s}_thigh", f"{s}_shank"], a) + m_y(hip - a, f_rest_h)
        k_ = moment([f"{s}_shank"], a) + m_y(knee[s] - a, f_rest_k)
        sw_h = moment(leg(o, "thigh"), hip)
        sw_k = moment(leg(o, "shank"), knee[o])
        return np.array([th0, h_, k_, sw_h, sw_k] if s == "left"
                        else [th0, sw_h, sw_k, h_, k_])

    np.testing.assert_allclose(out["stance_left"], stance("left"), atol=1e-9)
    np.testing.assert_allclose(out["stance_right"], stance("right"), atol=1e-9)
    alpha = 300.0 / 310.0  # eq. (8) from the given GRF
    assert out["alpha"][0] == pytest.approx(alpha)
    np.testing.assert_allclose(
        out["stance"], alpha * stance("left") + (1 - alpha) * stance("right"),
        atol=1e-9)


def test_rigid_strain_gauge_reads_link_side_torque():
    h = 0.0015
    u = np.array([6.0, -4.0, 3.0, 5.0])
    station, L = run_station(["drive=on", "drive_model=rigid", "controller=none",
                              f"time_step={h}"], duration=0.3,
                             log_period=h, command=u)
    plant, exo = station.plant, station.exo
    nq = plant.num_positions()
    vi = np.array([exo.joints[j].velocity_start() for j in JOINT_NAMES])
    v = L["plant_state"][:, nq + vi]
    link, fric = L["joint_torque_link"], L["friction_torque"]
    np.testing.assert_array_equal(L["motor_torque_applied"][1:], np.tile(u, (len(v) - 1, 1)))
    ir = station.params.drive.apparent_inertia
    assert ir == pytest.approx(1.87, abs=0.005)  # Table II
    n = np.arange(2, len(v))
    # Step m -> m+1 applies u and the friction of v[m]. The gauge, on the
    # link side of the gear, does not see the rotor's I_r q̈ (eq. 15 text),
    # and reads the mean over one 3 ms sample period = the 2 steps ending
    # at n (an integrating converter, sensors.py): mean friction, and the
    # mean q̈ = (v[n] - v[n-2]) / 2h.
    expected = (u - 0.5 * (fric[n - 1] + fric[n - 2])
                - ir * (v[n] - v[n - 2]) / (2 * h))
    np.testing.assert_allclose(link[n], expected, atol=1e-9)
    # The rotor term matters here: q̈ is large right after the start.
    assert np.max(np.abs(ir * (v[n] - v[n - 2]) / (2 * h))) > 1.0
    # Readings are sampled every 3 ms (2 plant steps) one plant step before
    # each controller tick (sensors.py "Timing": a one-tick loop delay), at
    # t = (2m+1)·h, right after the step 2m+1 -> 2m+2 (logged at index
    # 2m+2), and are that torque quantised to the sensor resolution,
    # 0.3 Nm hip / 0.1 Nm knee.
    res = np.array([0.3, 0.1, 0.3, 0.1])
    meas = L["joint_torque_measured"]
    k = np.arange(2, len(v), 2)
    np.testing.assert_allclose(meas[k], np.round(link[k] / res) * res,
                               atol=1e-9)
    steps = meas[k] / res
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)


def test_fast_truth_equals_drake_jacobian_form(posture):
    # evaluate() projects the bushing wrenches with the planar moment-arm
    # form of the Jacobians (+ a compiled kernel); evaluate_reference() is
    # the straightforward J_cᵀ W_c with Drake's frame rotations and
    # Jacobians. Random postures and rates far from aligned (every cuff
    # stretched and moving): equal to rounding (1e-9 Nm / N).
    station, ctx, _, _ = posture
    plant = station.plant
    truth = station.truth
    x0 = plant.GetPositionsAndVelocities(ctx)
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = x0 + rng.normal(0.0, 0.05, x0.size)
        grf = rng.uniform(-50.0, 80.0, 4)      # plates on and off the ground
        shoe = rng.uniform(-300.0, 300.0, 6)
        fast = truth.evaluate(x, grf, shoe)
        ref = truth.evaluate_reference(x, grf, shoe)
        assert set(fast) == set(ref)
        assert np.max(np.abs(ref["fly"])) > 10.0  # the cuffs are loaded
        for key in ref:
            np.testing.assert_allclose(fast[key], ref[key], rtol=0, atol=1e-9,
                                       err_msg=key)


def test_packed_truth_is_evaluate_in_port_order(posture):
    # packed() (one kernel: gather, airborne weights, α, the TRUTH_PORTS in
    # order) holds exactly what evaluate() returns, bit for bit, and the
    # given GRF and shoe wrenches; α of eq. (8) is 0.5 below 1 N in total.
    station, ctx, _, _ = posture
    truth = station.truth
    x0 = station.plant.GetPositionsAndVelocities(ctx)
    rng = np.random.default_rng(5)
    sl = block_slices(TRUTH_PORTS.items())
    for i in range(20):
        x = x0 + rng.normal(0.0, 0.05, x0.size)
        grf = rng.uniform(-50.0, 80.0, 4) if i else np.array([1, 0.3, 2, 0.4])
        shoe = rng.uniform(-300.0, 300.0, 6)
        out = truth.packed(x, grf, shoe)
        ref = truth.evaluate(x, grf, shoe)
        assert out.shape == (TRUTH_SIZE,)
        np.testing.assert_array_equal(out[sl["tau_int_true"]], ref["stance"])
        np.testing.assert_array_equal(out[sl["tau_int_joint_true"]],
                                      ref["joint"])
        np.testing.assert_array_equal(out[sl["tau_int_fly_true"]], ref["fly"])
        np.testing.assert_array_equal(out[sl["alpha_true"]], ref["alpha"])
        np.testing.assert_array_equal(out[sl["cuff_wrench"]], ref["wrench"])
        np.testing.assert_array_equal(out[sl["grf_true"]], grf)
        np.testing.assert_array_equal(out[sl["shoe_wrench"]], shoe)
        if i == 0:
            assert out[sl["alpha_true"]][0] == 0.5
