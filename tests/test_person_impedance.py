"""The person's joint impedance by gait phase (station/person_impedance.py,
models/person_impedance.yaml): the sourced values and their conversions,
the blended stance/swing schedule, the C++ feedback it feeds, and that the
default (uniform) person is built as before."""

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from exo_drake.experiments.batch.sweep import SweepConfig, plan_sweep
from exo_drake.config.scenario import ScenarioError, load_scenario
from exo_drake.station import make_station
from exo_drake.station.gait_reference import PERSON_COORDS
from exo_drake.station.person_impedance import (LEG_JOINTS, gain_trajectory,
                                                impedance_schedule,
                                                load_impedance,
                                                make_leg_impedance,
                                                actuator_gains,
                                                relax_weight,
                                                relaxation_trajectory,
                                                stance_weight)

NM_PER_DEG = 180.0 / np.pi
MASS = 71.6


@pytest.fixture(scope="module")
def station():
    return make_station(load_scenario(None, ["person.impedance=literature"]))


def test_yaml_values_are_the_stated_conversions():
    """Each value is the source's number converted as its comment says
    (van der Kooij 2022 range midpoints in N m/rad, Sup 2009 Table III
    2.2 km/h means in N m/deg, divided by 71.6 kg), to the 2-3 digits the
    file keeps."""
    imp = load_impedance()
    assert imp.reference_mass == MASS
    assert imp.hip.swing.stiffness == pytest.approx(50.0 / MASS, abs=0.005)
    assert imp.hip.swing.damping == pytest.approx(3.25 / MASS, abs=0.0005)
    assert imp.knee.swing.stiffness == pytest.approx(1.75 / MASS, abs=0.0005)
    assert imp.knee.swing.damping == pytest.approx(0.08 / MASS, abs=0.0001)
    knee_st = np.mean([2.5, 4.0, 3.0]) * NM_PER_DEG / MASS
    assert imp.knee.stance.stiffness == pytest.approx(knee_st, abs=0.005)
    knee_b = np.mean([0.05, 0.06, 0.02]) * NM_PER_DEG / MASS
    assert imp.knee.stance.damping == pytest.approx(knee_b, abs=0.0005)
    ankle_st = np.mean([3.0, 5.0, 4.0]) * NM_PER_DEG / MASS
    assert imp.ankle.stance.stiffness == pytest.approx(ankle_st, abs=0.005)
    ankle_sw = np.mean([0.4, 0.7]) * NM_PER_DEG / MASS
    assert imp.ankle.swing.stiffness == pytest.approx(ankle_sw, abs=0.005)
    # The ratios against today's 6 N m/(rad kg): the swing hip
    # 7-13x lower (6 / 0.70 = 8.6), the swing knee over 100x (250x).
    assert 7.0 < 6.0 / imp.hip.swing.stiffness < 13.0
    assert 6.0 / imp.knee.swing.stiffness > 100.0


def test_stance_weight_blends_at_the_reference_events(station):
    ref = station.reference
    imp = load_impedance()
    sf, h = ref.stance_fraction, 0.5 * imp.blend_time / ref.period
    w = stance_weight(ref, np.array([0.3, 0.9, sf, 0.0, 1.0 - h, sf + h]),
                      imp.blend_time)
    # Mid-stance 1, mid-swing 0, 0.5 at toe-off and heel strike (centred
    # blend), 0/1 at the window's edges.
    np.testing.assert_allclose(w, [1.0, 0.0, 0.5, 0.5, 0.0, 0.0], atol=1e-12)
    phi = np.linspace(0.0, 1.0, 30001)
    w = stance_weight(ref, phi, imp.blend_time)
    assert w.min() >= 0.0 and w.max() <= 1.0
    # Smooth: the largest step between 0.1 ms samples is the minimum-jerk
    # blend's peak slope 1.875 / window times the step, not a jump.
    step = (phi[1] - phi[0]) * ref.period
    assert np.max(np.abs(np.diff(w))) < 1.9 * step / imp.blend_time


def test_gain_trajectory_is_the_stride_periodic_schedule(station):
    ref, m = station.reference, MASS
    imp = load_impedance()
    traj = gain_trajectory(ref, imp, m, end_time=30.0)
    for t in (0.0137, 0.7, 1.2345, 2.13, 2.999):
        K, D = impedance_schedule(ref, imp, m, [t])
        want = np.hstack([np.diag(K[0]), np.diag(D[0])])
        for k in range(4):
            # Knots every 2 ms, first-order hold: exact off the blends, and
            # within the blend's curvature (< 0.1 % of the range) on them.
            np.testing.assert_allclose(traj.value(t + k * ref.period), want,
                                       atol=0.2, rtol=0)
    kc, dc_ = actuator_gains(imp, m)
    K, D = impedance_schedule(ref, imp, m, np.linspace(0, ref.period, 3001))
    np.testing.assert_allclose(K.min(axis=0), kc, rtol=1e-9)
    np.testing.assert_allclose(D.max(axis=0), dc_, rtol=1e-9)


def test_relaxation_goes_from_uniform_to_literature(station):
    """The first stride at the uniform gains (6, 0.3 per kg), then a
    minimum-jerk geometric blend to the literature schedule over
    ``relax_strides`` (3) strides, and nothing after."""
    ref, m = station.reference, MASS
    imp = load_impedance()
    T = ref.period
    np.testing.assert_allclose(relax_weight([0.0, T, 2.5 * T, 4 * T, 9 * T],
                                            ref, 3.0),
                               [1.0, 1.0, 0.5, 0.0, 0.0], atol=1e-12)
    extra = relaxation_trajectory(ref, imp, m, strides=3.0,
                                  uniform=(6.0, 0.3))
    base = gain_trajectory(ref, imp, m, end_time=30.0)
    t0 = 0.4 * T                              # stride 0, off the blends
    np.testing.assert_allclose((base.value(t0) + extra.value(t0))[:, :6],
                               np.eye(6) * 6.0 * m, atol=1e-9)
    np.testing.assert_allclose((base.value(t0) + extra.value(t0))[:, 6:],
                               np.eye(6) * 0.3 * m, atol=1e-9)
    for t in (4 * T + 0.1, 20.0):
        np.testing.assert_allclose(extra.value(t), 0.0, atol=1e-12)


def test_leg_impedance_is_k_e_plus_d_edot():
    """The C++ feedback of made-up states: u_fb = K e + D ė per leg joint,
    and the explicit part subtracts the actuators' own K_min, D_min."""
    order = ["pelvis_x", "pelvis_z", "trunk_pitch"] + list(LEG_JOINTS)
    order = order[::-1]                       # any actuator order
    nq = nv = 9
    qi = vi = np.arange(9)
    rng = np.random.default_rng(1)
    K, D = rng.uniform(10, 100, 6), rng.uniform(0.1, 5, 6)
    kmin, dmin = 0.5 * K, 0.2 * D
    gains = np.hstack([np.diag(K), np.diag(D)])
    b = DiagramBuilder()
    sys = b.AddSystem(make_leg_impedance(
        actuator_order=order, nq=nq, nv=nv, position_indices=qi,
        velocity_indices=vi, gains=gains, implicit_gains=(kmin, dmin)))
    xd, x = rng.normal(size=18), rng.normal(size=18)
    src_d = b.AddSystem(ConstantVectorSource(xd))
    src_x = b.AddSystem(ConstantVectorSource(x))
    b.Connect(src_d.get_output_port(), sys.GetInputPort("desired_state"))
    b.Connect(src_x.get_output_port(), sys.GetInputPort("plant_state"))
    d = b.Build()
    ctx = sys.GetMyContextFromRoot(d.CreateDefaultContext())
    act = [order.index(n) for n in LEG_JOINTS]
    pc = [PERSON_COORDS.index(n) for n in LEG_JOINTS]
    e = xd[act] - x[pc]
    edot = xd[9 + np.array(act)] - x[9 + np.array(pc)]
    np.testing.assert_allclose(sys.GetOutputPort("feedback_torque").Eval(ctx),
                               K * e + D * edot, rtol=1e-12)
    np.testing.assert_allclose(
        sys.GetOutputPort("explicit_torque_legs").Eval(ctx),
        (K - kmin) * e + (D - dmin) * edot, rtol=1e-12)


def test_literature_person_gets_the_constant_gains(station):
    """The joints' constant gains: the schedule's minimum stiffness, the
    maximum damping with the relaxation's uniform 0.3 N m s/(rad kg)
    included, the damping as the joint's own (implicit in SAP)."""
    kmin, dmin = actuator_gains(load_impedance(), MASS, 0.3)
    np.testing.assert_allclose(dmin, 0.3 * MASS)
    for i, name in enumerate(LEG_JOINTS):
        assert station.person.gains[name] == pytest.approx((kmin[i], dmin[i]))
        assert station.person.joints[name].default_damping() == pytest.approx(
            dmin[i])
        assert not station.person.actuators[name].has_controller()


def test_uniform_default_has_no_extra_systems():
    """The default person (uniform, no learning): the joints' PD and the
    reference's feed-forward into the actuators, no schedule, 430 N m/rad
    and 21.5 N m s/rad on every leg joint of the 71.6 kg subject."""
    st = make_station(load_scenario(None))
    names = {s.get_name() for s in st.diagram.GetSystems()}
    assert {"person_pd", "person_actuation"} <= names
    assert "leg_impedance" not in names and "person_leg_torque" not in names
    for name in LEG_JOINTS:
        assert st.person.gains[name] == pytest.approx((6.0 * MASS, 0.3 * MASS))


@pytest.mark.parametrize("override, field", [
    ("person.impedance=soft", "person.impedance"),
    ("person.learning_gain=1.5", "person.learning_gain"),
    ("person.learning_gain=0", "person.learning_gain"),
    ("person.impedance_file=/nonexistent.yaml", "person.impedance_file"),
    ("person.relax_strides=-1", "person.relax_strides"),
])
def test_bad_person_options_name_the_field(override, field):
    with pytest.raises(ScenarioError, match=field.replace(".", r"\.")):
        load_scenario(None, [override])


def test_bad_impedance_file_names_the_value(tmp_path):
    f = tmp_path / "imp.yaml"
    f.write_text("knee:\n  swing:\n    stiffness: -1.0\n")
    with pytest.raises(ScenarioError, match=r"knee\.swing\.stiffness"):
        load_impedance(f)


def test_impedance_is_a_sweep_field(tmp_path):
    """``exo-drake sweep --grid person.impedance=uniform,literature``: two
    points, each trial's scenario with its impedance (docs/sweeps.md)."""
    cfg = SweepConfig(grid=("person.impedance=uniform,literature",),
                      overrides=("person.learn_feedforward=true",),
                      controller="none", duration=21.0)
    trials = plan_sweep(cfg, tmp_path)
    assert [t.scenario.person.impedance for t in trials] == [
        "uniform", "literature"]
    assert all(t.scenario.person.learn_feedforward for t in trials)
