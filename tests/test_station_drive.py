"""The compliant drive (station/exo_plant.py): a rotor on its own joint,
coupled to the link by the transmission's spring-damper (a compliant SAP
distance constraint), the gauge reading the torque in it.

1. The constraint realises the torsional law τ = k (θ_r − θ_l) +
   d (θ̇_r − θ̇_l): with the rotor locked, a link loaded by gravity settles
   at the deflection τ_g / k, and released from a deflection it rings at
   sqrt(k / I) with damping ratio d / (2 sqrt(k I)), I the link's inertia
   about its joint (from the plant's mass matrix).
2. In the station, ``joint_torque_link`` is that law on the plant state
   and the strain-gauge reading is it, sampled and quantised; the encoders
   read the rotor (the motor side).
"""

import dataclasses as dc

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import JointActuatorIndex
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from _station_sim import run_station
from exo_drake.dynamics.model import add_exo
from exo_drake.config.params import JOINT_NAMES, load_params
from exo_drake.config.scenario import load_scenario
from exo_drake.station.station import make_station
from exo_drake.station.exo_plant import (ExoModel, add_compliant_drives,
                                         drive_index_map,
                                         transmission_torque_matrix)


def _hanging(params, *, h=5e-4):
    """Backpack welded, legs hanging with the compliant drives; the left
    knee's rotor locked at 0, the right leg's joints locked."""
    b = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(b, time_step=h)
    inst = add_exo(plant, params, actuated=False)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("backpack", inst),
                     RigidTransform([0.0, 0.0, 1.5]))
    joints = {j: plant.GetJointByName(j, inst) for j in
              JOINT_NAMES + ("left_ankle", "right_ankle")}
    rotors = add_compliant_drives(plant, params, inst, joints)
    for i in range(plant.num_actuators()):
        act = plant.get_mutable_joint_actuator(JointActuatorIndex(i))
        act.set_default_rotor_inertia(params.drive.rotor_inertia)
        act.set_default_gear_ratio(params.drive.gear_ratio)
    plant.Finalize()
    zero = b.AddSystem(ConstantVectorSource(np.zeros(4)))
    b.Connect(zero.get_output_port(), plant.get_actuation_input_port())
    log = LogVectorOutput(plant.get_state_output_port(), b, h)
    diagram = b.Build()
    sim = Simulator(diagram)
    ctx = plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    for name in ("left_hip", "right_hip", "right_knee", "left_ankle",
                 "right_ankle"):
        joints[name].Lock(ctx)
    # The left knee's rotor held at -1 rad (the shank out at -57 deg, so
    # gravity loads the spring), the other rotors at 0.
    rotors["left_knee"].set_angle(ctx, -1.0)
    for name in JOINT_NAMES:
        rotors[name].Lock(ctx)
    exo = ExoModel(inst, None, {}, joints, {}, True, "compliant", rotors)
    return sim, plant, ctx, joints, exo, log


def test_transmission_constraint_is_the_torsional_spring_damper():
    params = load_params()
    k = params.drive.transmission_stiffness
    d = params.drive.transmission_damping
    sim, plant, ctx, joints, exo, log = _hanging(params)
    knee = joints["left_knee"]
    # Static: the shank held out at -57 deg by its locked rotor.
    knee.set_angle(ctx, -1.0)
    sim.Initialize()
    sim.AdvanceTo(1.0)
    q = knee.get_angle(ctx)
    g = -plant.CalcGravityGeneralizedForces(ctx)[knee.velocity_start()]
    # Equilibrium k (0 - θ_l) = g(θ_l) (eq. 1 sign: g on the left side),
    # with θ_l near -1 rad: a deflection of about g / k = 0.1 mrad.
    rotor_angle = exo.rotors["left_knee"].get_angle(ctx)
    assert rotor_angle == -1.0
    assert abs(g) > 1.0
    assert k * (rotor_angle - q) == pytest.approx(g, rel=0.02)
    # Torque law of transmission_torque_matrix on this plant.
    G = transmission_torque_matrix(plant, exo, params)
    x = plant.GetPositionsAndVelocities(ctx)
    rate = (exo.rotors["left_knee"].get_angular_rate(ctx)
            - knee.get_angular_rate(ctx))
    assert (G @ x)[1] == pytest.approx(k * (rotor_angle - q) + d * rate,
                                       rel=1e-12)

    # Dynamic, with a lighter damping so that it rings: released 10 mrad
    # off its equilibrium, the link rings at w = sqrt(k / I) with damping
    # ratio d / (2 sqrt(k I)).
    d = 20.0
    params = dc.replace(params, drive=dc.replace(params.drive,
                                                 transmission_damping=d))
    # (SAP's implicit step damps a mode of frequency w by about w h / 2
    # more: a short step keeps that out of the check.)
    sim, plant, ctx, joints, exo, log = _hanging(params, h=5e-5)
    knee = joints["left_knee"]
    knee.set_angle(ctx, -1.0)
    sim.Initialize()
    sim.AdvanceTo(0.3)
    q = knee.get_angle(ctx)
    vi = knee.velocity_start()
    inertia = plant.CalcMassMatrix(ctx)[vi, vi]
    t0 = sim.get_context().get_time()
    knee.set_angle(ctx, q + 0.01)
    sim.AdvanceTo(t0 + 0.2)
    data = log.FindLog(sim.get_context())
    t, xs = data.sample_times(), data.data()
    sel = t > t0
    dev = xs[knee.position_start(), sel] - q
    wn = np.sqrt(k / inertia)
    zeta = d / (2.0 * np.sqrt(k * inertia))
    assert 0.05 < zeta < 0.3  # a ringing single mode here
    # Envelope after one damped period: exp(-zeta wn T_d).
    wd = wn * np.sqrt(1.0 - zeta ** 2)
    i_peak = np.argmin(np.abs(t[sel] - t0 - 2 * np.pi / wd))
    expected = 0.01 * np.exp(-zeta * wn * 2 * np.pi / wd)
    assert abs(dev[i_peak]) == pytest.approx(expected, rel=0.25, abs=2e-5)


def test_station_gauge_reads_the_transmission_torque():
    h = 0.0015
    u = np.array([6.0, -4.0, 3.0, 5.0])
    station, L = run_station(["drive=on", "drive_model=compliant",
                              "controller=none", f"time_step={h}"],
                             duration=0.3, log_period=h, command=u)
    plant, exo, params = station.plant, station.exo, station.params
    assert exo.compliant
    G = transmission_torque_matrix(plant, exo, params)
    x = L["plant_state"]
    np.testing.assert_allclose(L["joint_torque_link"], x @ G.T, atol=1e-9)
    # Sampled every 3 ms (2 plant steps), as the rigid drive's gauge
    # (tests/test_station_truth.py: the same log alignment), and quantised
    # to 0.3 Nm hip / 0.1 Nm knee; no window here: the transmission torque
    # is a state of the plant, smooth on the plant step.
    res = np.array([0.3, 0.1, 0.3, 0.1])
    link, meas = L["joint_torque_link"], L["joint_torque_measured"]
    k = np.arange(2, len(link), 2)
    np.testing.assert_allclose(meas[k], np.round(link[k] / res) * res,
                               atol=1e-9)
    assert np.max(np.abs(link)) > 1.0
    # The encoders read the rotor: the drive coordinates, not the links.
    dq, dv = drive_index_map(plant, exo)
    assert not np.intersect1d(dq, [exo.joints[j].position_start()
                                   for j in JOINT_NAMES]).size


def test_drive_springs_start_wound_to_the_holding_torque():
    # Standing on the left leg (static reference, α = 1): the gauges read
    # the eq. 4-8 holding torque from the first sample, and with the motors
    # commanding it the exo stays put: measured max |Δq| 0.16 deg over
    # 0.3 s (the lifted right leg's foot rests its shoe in the plate). With
    # zero command the wound springs unwind through the 1.87 kg m² rotors
    # and the right hip moves 1.1 deg: the torque is what holds the exo.
    ov = ["person.motion=stand_left", "drive_model=compliant"]
    station = make_station(load_scenario(None, ov))
    tau0 = station.holding_torque(0.0)
    assert np.abs(tau0).max() > 4.0          # knee 4.5 Nm, right hip 6.1 Nm
    res = np.array([0.3, 0.1, 0.3, 0.1])     # gauge resolution
    moved = {}
    for name, cmd in (("hold", tau0), ("zero", np.zeros(4))):
        _, L = run_station(ov, duration=0.3, log_period=0.003, command=cmd)
        np.testing.assert_allclose(L["joint_torque_measured"][0], tau0,
                                   atol=0.5 * res.max() + 1e-9)
        q = L["joint_position"]
        moved[name] = np.degrees(np.abs(q - q[0]).max())
    assert moved["hold"] < 0.3
    assert moved["zero"] > 0.8
