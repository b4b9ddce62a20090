"""Drive model, the rigid drive's gauge window and sensors as single
systems: FixValue the inputs, evaluate outputs / the periodic update,
compare with hand numbers."""

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator
import pytest

from exo_drake.config.params import load_params
from exo_drake.station.drive import (TRUE_COULOMB_BAND, make_drive,
                                     true_friction)
from exo_drake.station.rigid_gauge import RigidGaugeWindow
from exo_drake.config.scenario import SensorOptions
from exo_drake.station.contact_totals import ContactTotals
from exo_drake.station.sensors import (NOISE_BLOCK, SAMPLE_SIZE,
                                       SAMPLE_SLICES, SensorSampler, _Noise,
                                       gaussian, quantise)


@pytest.fixture(scope="module")
def params():
    return load_params()


def _drive(params, on=True):
    # A fake plant layout: nq = 3, nv = 6; the 4 joints at v indices 1..4.
    return make_drive(params, drive_on=on, nq=3, nv=6,
                      velocity_indices=[1, 2, 3, 4], actuator_order=[0, 2, 1, 3])


def _eval(system, port, inputs):
    ctx = system.CreateDefaultContext()
    for name, val in inputs.items():
        system.GetInputPort(name).FixValue(ctx, val)
    return system.GetOutputPort(port).Eval(ctx), ctx


def test_rigid_gauge_window_is_the_mean_over_the_last_steps():
    """The rigid drive's integrating gauge: with window_steps = 3 and four
    recorded steps, the mean of the last three τ_motor − τ_fric minus I_r
    (q̇ now − q̇ three steps ago) / 3h. Before any step 0; after one step,
    that step's values."""
    h, i_r = 0.001, 1.87
    g = RigidGaugeWindow(nq=3, nv=6, velocity_indices=[1, 2, 3, 4],
                         reflected_inertia=i_r, time_step=h, window_steps=3)
    sim = Simulator(g)
    ctx = sim.get_mutable_context()

    def inputs(rate, command, friction):
        x = np.zeros(9)
        x[3 + np.array([1, 2, 3, 4])] = rate
        g.GetInputPort("plant_state").FixValue(ctx, x)
        g.GetInputPort("motor_torque_applied").FixValue(ctx, np.full(4, command))
        g.GetInputPort("friction_torque").FixValue(ctx, np.full(4, friction))

    inputs(0.0, 10.0, 1.0)
    sim.Initialize()
    np.testing.assert_array_equal(g.GetOutputPort("joint_torque_link").Eval(ctx), 0)
    rates = [0.0, 0.5, 1.0, 2.0]           # joint rate at the start of step j
    cmds = [10.0, 20.0, 30.0, 40.0]        # command during step j
    fric = [1.0, 2.0, 3.0, 4.0]            # friction during step j
    for j, (w, u, f) in enumerate(zip(rates, cmds, fric)):
        inputs(w, u, f)
        sim.AdvanceTo((j + 0.5) * h)       # the record at t = j h
        if j == 0:
            # One step: 10 - 1 - 1.87 (0 - 0) / 1 ms = 9 Nm.
            inputs(0.0, 0.0, 0.0)
            np.testing.assert_allclose(
                g.GetOutputPort("joint_torque_link").Eval(ctx), 9.0)
    inputs(3.0, 0.0, 0.0)                  # the state after step 3
    link = g.GetOutputPort("joint_torque_link").Eval(ctx)
    # (20 + 30 + 40)/3 - (2 + 3 + 4)/3 - 1.87 (3.0 - 0.5) / 3 ms = -1528.3.
    np.testing.assert_allclose(link, 30.0 - 3.0 - i_r * 2.5 / 0.003)
    with pytest.raises(ValueError, match="window_steps"):
        RigidGaugeWindow(nq=3, nv=6, velocity_indices=[1, 2, 3, 4],
                         reflected_inertia=i_r, time_step=h, window_steps=0)


def test_drive_saturates(params):
    d = _drive(params)
    x = np.zeros(9)
    u = np.array([100.0, -95.0, np.inf, 12.0])
    act, _ = _eval(d, "actuation", {"motor_torque": u, "plant_state": x})
    # ±80 Nm (Section II-A; +inf too), then the actuator order [0, 2, 1, 3].
    np.testing.assert_allclose(act, [80.0, 80.0, -80.0, 12.0])
    applied, _ = _eval(d, "motor_torque_applied",
                       {"motor_torque": u, "plant_state": x})
    np.testing.assert_allclose(applied, [80.0, -80.0, 80.0, 12.0])


def test_true_friction_resists_motion(params):
    d = _drive(params)
    qd = np.array([0.5, -1.0, 0.0, 2.0])
    x = np.zeros(9)
    x[3 + 1: 3 + 5] = qd
    gf, _ = _eval(d, "generalized_force", {"motor_torque": np.zeros(4),
                                            "plant_state": x})
    c0 = np.array(params.drive.coulomb)
    c1 = np.array(params.drive.viscous)
    # Table III, LH at 0.5 rad/s: 5.01 tanh(50) + 4.58 * 0.5 = 7.30 Nm.
    expected = c0 * np.tanh(qd / TRUE_COULOMB_BAND) + c1 * qd
    assert expected[0] == pytest.approx(7.30, abs=0.01)
    np.testing.assert_allclose(gf[1:5], -expected)
    assert gf[0] == 0.0 and gf[5] == 0.0
    assert np.all(gf[1:5] * qd <= 0)  # never adds energy


def test_drive_ports_agree(params):
    # actuation = motor_torque_applied in the actuator order [0, 2, 1, 3];
    # generalized_force = -friction_torque at v indices 1..4, 0 elsewhere;
    # the C++ friction is the numpy law (drive.true_friction) to rounding.
    d = _drive(params)
    x = np.zeros(9)
    qd = np.array([0.5, -1.0, 0.003, 2.0])
    x[3 + 1: 3 + 5] = qd
    inputs = {"motor_torque": np.array([100.0, -95.0, -3.0, 12.0]),
              "plant_state": x}
    act, _ = _eval(d, "actuation", inputs)
    gf, _ = _eval(d, "generalized_force", inputs)
    u, _ = _eval(d, "motor_torque_applied", inputs)
    f, _ = _eval(d, "friction_torque", inputs)
    np.testing.assert_array_equal(act, u[[0, 2, 1, 3]])
    np.testing.assert_array_equal(gf, np.r_[0.0, -f, 0.0])
    np.testing.assert_allclose(
        f, true_friction(qd, params.drive.coulomb, params.drive.viscous),
        rtol=1e-14, atol=0.0)
    # In the Coulomb band: 0.003 rad/s gives tanh(0.3) of c0 (plus c1 q̇).
    assert f[2] == pytest.approx(params.drive.coulomb[2] * np.tanh(0.3)
                                 + params.drive.viscous[2] * 0.003, rel=1e-12)


def test_no_drive_applies_nothing(params):
    d = _drive(params, on=False)
    x = np.zeros(9)
    x[4:8] = 1.0
    act, _ = _eval(d, "actuation", {"motor_torque": np.full(4, 30.0),
                                     "plant_state": x})
    gf, _ = _eval(d, "generalized_force", {"motor_torque": np.full(4, 30.0),
                                            "plant_state": x})
    np.testing.assert_array_equal(act, 0.0)
    np.testing.assert_array_equal(gf, 0.0)


def _sampler(params, **options):
    """The sensors on a fake plant layout: nq = nv = 5, the encoders at
    positions / velocities 0..3, the backpack at 4; no contact bodies (the
    force plates read what ``measure`` is given)."""
    plant = MultibodyPlant(0.0)
    plant.Finalize()
    seed = options.pop("seed", 0)
    contact = ContactTotals(plant, left_bodies=[], right_bodies=[])
    s = SensorSampler(params, contact,
                      period=0.003, nq=5, nv=5,
                      position_indices=[0, 1, 2, 3],
                      velocity_indices=[0, 1, 2, 3], pitch_index=4,
                      rate_index=4, options=SensorOptions(**options),
                      seed=seed)
    ctx = s.CreateDefaultContext()
    s.GetInputPort("plant_state").FixValue(ctx, np.zeros(10))
    s.GetInputPort("joint_torque_link").FixValue(ctx, np.zeros(4))
    s.GetInputPort("contact_message").FixValue(ctx, contact.message_model())
    return s, ctx


def _port(sample, name):
    return sample[SAMPLE_SLICES[name]]


def test_sensor_sample_layout_is_the_sensor_ports(params):
    # One state vector holding the contract's sensor ports in order
    # (4 + 4 + 4 + 1 + 1 + 2 + 2 = 18); the encoders read the plant state
    # entries they are given, positions then rates.
    assert SAMPLE_SIZE == 18
    s, ctx = _sampler(params)
    x = np.arange(10.0) / 10.0
    s.GetInputPort("plant_state").FixValue(ctx, x)
    out = s.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector(0).CopyToVector()
    np.testing.assert_allclose(_port(out, "joint_position"), [0, .1, .2, .3])
    np.testing.assert_allclose(_port(out, "joint_velocity"), [.5, .6, .7, .8])
    np.testing.assert_allclose(_port(out, "backpack_pitch"), [0.4])
    np.testing.assert_allclose(_port(out, "backpack_rate"), [0.9])
    # No contact in the results: the plates read 0 N.
    np.testing.assert_array_equal(_port(out, "grf_left"), 0.0)


def test_strain_gauge_samples_and_quantises(params):
    s, ctx = _sampler(params)
    s.GetInputPort("joint_torque_link").FixValue(ctx, [6.13, 11.0, -9.24, 1.87])
    state = s.EvalUniquePeriodicDiscreteUpdate(ctx)
    # Quantised to 0.3 (hips) / 0.1 (knees): 6.0, 11.0, -9.3, 1.9.
    np.testing.assert_allclose(
        _port(state.get_vector(0).CopyToVector(), "joint_torque_measured"),
        [6.0, 11.0, -9.3, 1.9], atol=1e-12)


def test_strain_gauge_noise_is_seeded(params):
    def reading(seed, t):
        s, ctx = _sampler(params, torque_noise_std=0.5,
                          torque_quantise=False, seed=seed)
        ctx.SetTime(t)
        out = s.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector(0)
        return _port(out.CopyToVector(), "joint_torque_measured")
    a, b, c = reading(7, 0.3), reading(7, 0.3), reading(8, 0.3)
    np.testing.assert_array_equal(a, b)           # same seed and sample
    assert not np.allclose(a, c)                  # another seed differs
    np.testing.assert_allclose(a, 0.5 * gaussian(7, 1, 100, 4))


def test_quantise_rounds_to_nearest_step():
    np.testing.assert_allclose(quantise(np.array([0.44, 0.46, -0.16]),
                                        np.array([0.3, 0.3, 0.1])),
                               [0.3, 0.6, -0.2])


def test_imu_bias_and_grf_modes(params):
    s, ctx = _sampler(params, imu_pitch_bias=0.01, imu_rate_bias=-0.02)
    x = np.zeros(10)
    x[4], x[9] = 0.1, 0.5
    s.GetInputPort("plant_state").FixValue(ctx, x)
    out = s.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector(0).CopyToVector()
    assert _port(out, "backpack_pitch")[0] == pytest.approx(0.11)
    assert _port(out, "backpack_rate")[0] == pytest.approx(0.48)
    f = [12.0, 400.0, -8.0, 300.0]
    for mode, expect in (("force_plate", f), ("insole", [0, 400.0, 0, 300.0])):
        s, ctx = _sampler(params, grf_mode=mode)
        out = s.measure(ctx, np.array(f))
        np.testing.assert_allclose(np.concatenate(
            [_port(out, "grf_left"), _port(out, "grf_right")]), expect)
    with pytest.raises(ValueError, match="sensors.grf_mode"):
        _sampler(params, grf_mode="plates")


def test_force_plates_hold_their_value_at_initialization(params):
    # The initialization sample reads every sensor but the plates, which
    # keep the state's value (the station writes the static load there:
    # before the plant's first step its contact results are empty).
    s, ctx = _sampler(params)
    held = np.zeros(SAMPLE_SIZE)
    held[SAMPLE_SLICES["grf_left"]] = [1.0, 350.0]
    held[SAMPLE_SLICES["grf_right"]] = [-2.0, 250.0]
    ctx.SetDiscreteState(0, held)
    x = np.full(10, 0.2)
    s.GetInputPort("plant_state").FixValue(ctx, x)
    sim = Simulator(s, ctx)
    sim.Initialize()
    out = ctx.get_discrete_state(0).CopyToVector()
    np.testing.assert_allclose(_port(out, "grf_left"), [1.0, 350.0])
    np.testing.assert_allclose(_port(out, "grf_right"), [-2.0, 250.0])
    np.testing.assert_allclose(_port(out, "joint_position"), 0.2)


def test_noise_is_the_same_in_any_order_and_across_blocks():
    # Channel noise is drawn NOISE_BLOCK samples at a time, but sample k is
    # a function of (seed, channel, k) alone: read forwards, backwards,
    # jumping across block boundaries, it equals gaussian(seed, c, k).
    ks = [0, 1, NOISE_BLOCK - 1, NOISE_BLOCK, 5 * NOISE_BLOCK + 3, 2, 7000]
    ref = {k: gaussian(11, 1, k, 4) for k in ks}
    noise = _Noise(11, 1, 4)
    for k in ks + ks[::-1]:
        np.testing.assert_array_equal(noise(k), ref[k])
    # Neighbouring samples, also across a block boundary, are not equal.
    assert not np.allclose(ref[NOISE_BLOCK - 1], ref[NOISE_BLOCK])
    assert not np.allclose(ref[0], ref[1])
    # Over many samples: N(0, 1) (10^4 values: mean within 0.05, std
    # within 0.03 of 1, about 5 standard errors).
    v = np.concatenate([gaussian(3, 1, k, 4) for k in range(2500)])
    assert abs(v.mean()) < 0.05 and abs(v.std() - 1.0) < 0.03
