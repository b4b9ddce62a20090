"""The person's joint PD law (station/person.py): K (q_d − q) + D v_d from
the state at each plant step (a C++ MatrixGain), −D v as the joint's own
damping (implicit in SAP), and their sum with the feed-forward logged as
``human_joint_torque``."""

import numpy as np
import pytest
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import RevoluteJoint, SpatialInertia, UnitInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from exo_drake.config.scenario import load_scenario
from exo_drake.station import make_station
from exo_drake.station.gait_reference import PERSON_COORDS
from exo_drake.station.person import (LEG_JOINTS, joint_torque_matrix,
                                      make_person_pd, person_coordinate_map)

MASS = 71.6   # the default (cohort-mean) subject [kg]


@pytest.fixture(scope="module")
def station():
    return make_station(load_scenario(None))


def _order(person):
    return [n for n, _ in sorted(person.actuators.items(),
                                 key=lambda kv: int(kv[1].index()))]


def _pd_torque(station, xd, x):
    """The explicit part's output (actuator order) for [q_d, v_d] ``xd`` and
    the plant state ``x``."""
    plant, person = station.plant, station.person
    qi, _ = person_coordinate_map(plant, person)
    pd = make_person_pd(person, actuator_order=_order(person),
                        nq=plant.num_positions(), nv=plant.num_velocities(),
                        position_indices=qi)
    ctx = pd.CreateDefaultContext()
    pd.GetInputPort("desired_state").FixValue(ctx, xd)
    pd.GetInputPort("plant_state").FixValue(ctx, x)
    return pd.GetOutputPort("pd_torque").Eval(ctx)


def test_gains_are_the_scenario_s_and_no_actuator_is_sap_pd(station):
    person = station.person
    # default.yaml: legs 6 N m/rad/kg and 0.3 N m s/rad/kg; rails 5e4 N/m,
    # 5e3 N s/m; trunk 5e3 N m/rad, 500 N m s/rad.
    assert person.gains["left_knee"] == pytest.approx((6.0 * MASS, 0.3 * MASS))
    assert person.gains["pelvis_x"] == pytest.approx((5e4, 5e3))
    assert person.gains["trunk_pitch"] == pytest.approx((5e3, 500.0))
    for c in PERSON_COORDS:
        assert person.joints[c].default_damping() == person.gains[c][1]
        assert not person.actuators[c].has_controller()


def test_explicit_part_is_stiffness_and_the_reference_damping(station):
    plant, person = station.plant, station.person
    order = _order(person)
    nq, nv = plant.num_positions(), plant.num_velocities()
    qi, _ = person_coordinate_map(plant, person)
    rng = np.random.default_rng(3)
    xd = rng.normal(size=18)
    x = rng.normal(size=nq + nv)
    out = _pd_torque(station, xd, x)
    for a, name in enumerate(order):
        k, d = person.gains[name]
        c = PERSON_COORDS.index(name)
        assert out[a] == pytest.approx(k * (xd[a] - x[qi[c]]) + d * xd[9 + a],
                                       rel=1e-13)


def test_logged_joint_torque_is_the_whole_pd_law_plus_feedforward(station):
    """Net actuation (PD explicit part + feed-forward) plus −D v: the law
    K (q_d − q) + D (v_d − v) + τ_ff, as the SAP PD actuators applied it."""
    plant, person = station.plant, station.person
    order = _order(person)
    nq, nv = plant.num_positions(), plant.num_velocities()
    qi, vi = person_coordinate_map(plant, person)
    m = joint_torque_matrix(person, actuator_order=order, nq=nq, nv=nv,
                            velocity_indices=vi)
    rng = np.random.default_rng(4)
    xd, x, ff = rng.normal(size=18), rng.normal(size=nq + nv), rng.normal(size=9)
    net = _pd_torque(station, xd, x) + ff
    tau = m @ np.concatenate([net, x])
    for r, name in enumerate(LEG_JOINTS):
        a, c = order.index(name), PERSON_COORDS.index(name)
        k, d = person.gains[name]
        law = (k * (xd[a] - x[qi[c]]) + d * (xd[9 + a] - x[nq + vi[c]])
               + ff[a])
        assert tau[r] == pytest.approx(law, rel=1e-12)


def test_station_joint_torque_port_reads_actuation_and_damping(station):
    """In the built station: human_joint_torque = the person's actuation
    input plus −D v of the current state (21.5 N m s/rad × v)."""
    b = DiagramBuilder()
    b.AddSystem(station.diagram)
    zero = b.AddSystem(ConstantVectorSource(np.zeros(4)))
    b.Connect(zero.get_output_port(), station.diagram.GetInputPort("motor_torque"))
    d = b.Build()
    ctx = d.CreateDefaultContext()
    station.set_initial_state(ctx, 0.0)
    plant, person = station.plant, station.person
    pctx = plant.GetMyMutableContextFromRoot(ctx)
    qi, vi = person_coordinate_map(plant, person)
    v = plant.GetVelocities(pctx).copy()
    v[vi[PERSON_COORDS.index("left_knee")]] = 2.0     # rad/s
    plant.SetVelocities(pctx, v)
    before = station.diagram.GetOutputPort("human_joint_torque").Eval(
        station.diagram.GetMyContextFromRoot(ctx)).copy()
    v[vi[PERSON_COORDS.index("left_knee")]] = 3.0
    plant.SetVelocities(pctx, v)
    after = station.diagram.GetOutputPort("human_joint_torque").Eval(
        station.diagram.GetMyContextFromRoot(ctx))
    # 1 rad/s more: the damping −21.48 N m (the net actuation is sampled,
    # the step's, so unchanged by setting v).
    k = LEG_JOINTS.index("left_knee")
    assert after[k] - before[k] == pytest.approx(-0.3 * MASS, rel=1e-12)


def test_joint_damping_is_implicit_in_the_discrete_plant():
    """Why the damping is the joint's own: Drake's discrete plant (SAP)
    integrates it implicitly. A free joint, I = 0.02 kg m² (a foot about
    its ankle), d = 1000 N m s/rad, h = 1.5 ms: d h / I = 75, where an
    explicit step would give v₁ = (1 − 75) v₀ = −74 v₀; implicit Euler
    gives v₁ = I / (I + h d) v₀ = 0.013158 v₀."""
    h = 0.0015
    b = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(
        time_step=h, discrete_contact_approximation="sap"), b)
    body = plant.AddRigidBody("foot", SpatialInertia(
        1.0, np.zeros(3), UnitInertia(0.02, 0.02, 0.02)))
    joint = plant.AddJoint(RevoluteJoint("ankle", plant.world_frame(),
                                         body.body_frame(), [0.0, 1.0, 0.0]))
    joint.set_default_damping(1000.0)
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, 0.0])
    plant.Finalize()
    sim = Simulator(b.Build())
    ctx = plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    plant.SetVelocities(ctx, [1.0])
    sim.AdvanceTo(0.5 * h)                 # one step, the one at t = 0
    assert plant.GetVelocities(ctx)[0] == pytest.approx(0.02 / (0.02 + h * 1000.0),
                                                        rel=1e-9)
