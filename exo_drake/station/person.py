"""The simulated person: a planar multibody in the station's MultibodyPlant.

HAT, thighs, shanks and feet (:mod:`anthropometry`), frames coinciding with
the exo's when the joints are aligned. The pelvis follows the treadmill
path through stiff PD joints ``pelvis_x``, ``pelvis_z``, ``trunk_pitch``
(the hands on the rails); hips, knees and ankles are actuators tracking
:mod:`gait_reference` plus the feed-forward of the person's inverse
dynamics along it with the designed ground reaction. Each joint's PD law
is split as a muscle acts: the stiffness and the reference's damping term,
K (q_d − q) + D v_d, computed from the state at each plant step (a C++
``MatrixGain``, :func:`make_person_pd`), and the damping −D v as the
joint's own damping, which SAP integrates implicitly, so the stiff gains
stay stable (docs/architecture.md: ωh = 0.2 at the ankle). Their sum with
the feed-forward is ``human_joint_torque`` (Table VII stand-in). In full:
docs/architecture.md, "Simulation station, ...".
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.geometry import Box, ProximityProperties, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (FixedOffsetFrame, JacobianWrtVariable,
                                    PrismaticJoint, RevoluteJoint,
                                    SpatialInertia, RotationalInertia,
                                    UnitInertia)

from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import MatrixGain, Multiplexer

from exo_drake.dynamics.model import CONTACT_RADIUS
from exo_drake.station.anthropometry import Anthropometry
from exo_drake.station.gait_fit import rot, s5
from exo_drake.station.gait_reference import PERSON_COORDS, GaitReference

AXIS = np.array([0.0, -1.0, 0.0])
LEG_JOINTS = PERSON_COORDS[3:]      # left hip, knee, ankle, right hip, knee, ankle
SIDES = ("left", "right")
SKIN = "0.9 0.75 0.6 0.6"


@dc.dataclass
class PersonModel:
    """Handles of the person in a plant (bodies, joints, actuators by name)."""

    instance: object
    bodies: dict
    joints: dict        # PERSON_COORDS -> joint
    actuators: dict     # PERSON_COORDS -> JointActuator
    anthro: Anthropometry
    hip_width: float
    gains: dict = dc.field(default_factory=dict)   # coord -> (K, D), set_person_gains

    def foot_points(self) -> dict:
        """Heel and ball points in each foot frame [x, y, z] (sole level)."""
        a = self.anthro
        return {"heel": np.array([-a.heel_back, 0.0, -a.ankle_height]),
                "ball": np.array([a.ball_forward, 0.0, -a.ankle_height])}


def _spatial(seg_mass: float, com: np.ndarray, inertia: float) -> SpatialInertia:
    return SpatialInertia.MakeFromCentralInertia(
        seg_mass, com, RotationalInertia(inertia, inertia, inertia))


def add_person(plant: MultibodyPlant, anthro: Anthropometry, *,
               hip_width: float, contact: ProximityProperties | None = None,
               name: str = "person") -> PersonModel:
    """Add the person (bodies, joints, PD-ready actuators) to ``plant``.

    ``contact``: proximity properties of the heel/ball spheres (None = no
    collision geometry, e.g. for the inverse-dynamics plant).
    """
    inst = plant.AddModelInstance(name)
    a = anthro
    bodies, joints = {}, {}
    tiny = SpatialInertia(1e-3, np.zeros(3), UnitInertia(1e-3, 1e-3, 1e-3))
    bodies["pelvis_slider_x"] = plant.AddRigidBody("pelvis_slider_x", inst, tiny)
    bodies["pelvis_slider_z"] = plant.AddRigidBody("pelvis_slider_z", inst, tiny)
    bodies["hat"] = plant.AddRigidBody(
        "hat", inst, _spatial(a.hat.mass, np.array([0, 0, a.hat.com]),
                              a.hat.inertia))
    joints["pelvis_x"] = plant.AddJoint(PrismaticJoint(
        "pelvis_x", plant.world_frame(), bodies["pelvis_slider_x"].body_frame(),
        [1.0, 0.0, 0.0]))
    joints["pelvis_z"] = plant.AddJoint(PrismaticJoint(
        "pelvis_z", bodies["pelvis_slider_x"].body_frame(),
        bodies["pelvis_slider_z"].body_frame(), [0.0, 0.0, 1.0]))
    joints["trunk_pitch"] = plant.AddJoint(RevoluteJoint(
        "trunk_pitch", bodies["pelvis_slider_z"].body_frame(),
        bodies["hat"].body_frame(), AXIS))
    for side, y in (("left", hip_width / 2), ("right", -hip_width / 2)):
        th = plant.AddRigidBody(f"{side}_thigh", inst, _spatial(
            a.thigh.mass, np.array([0, 0, -a.thigh.com]), a.thigh.inertia))
        sh = plant.AddRigidBody(f"{side}_shank", inst, _spatial(
            a.shank.mass, np.array([0, 0, -a.shank.com]), a.shank.inertia))
        ft = plant.AddRigidBody(f"{side}_foot", inst, _spatial(
            a.foot.mass, np.array([a.foot_com_x, 0, a.foot_com_z]),
            a.foot.inertia))
        bodies[f"{side}_thigh"], bodies[f"{side}_shank"] = th, sh
        bodies[f"{side}_foot"] = ft
        hip_frame = plant.AddFrame(_fixed(f"{side}_hip_on_hat", bodies["hat"],
                                          [0, y, 0]))
        knee_frame = plant.AddFrame(_fixed(f"{side}_knee_on_thigh", th,
                                           [0, 0, -a.thigh.length]))
        ankle_frame = plant.AddFrame(_fixed(f"{side}_ankle_on_shank", sh,
                                            [0, 0, -a.shank.length]))
        joints[f"{side}_hip"] = plant.AddJoint(RevoluteJoint(
            f"{side}_hip", hip_frame, th.body_frame(), AXIS))
        joints[f"{side}_knee"] = plant.AddJoint(RevoluteJoint(
            f"{side}_knee", knee_frame, sh.body_frame(), AXIS))
        joints[f"{side}_ankle"] = plant.AddJoint(RevoluteJoint(
            f"{side}_ankle", ankle_frame, ft.body_frame(), AXIS))
    actuators = {c: plant.AddJointActuator(f"{c}_actuator", joints[c])
                 for c in PERSON_COORDS}
    model = PersonModel(inst, bodies, joints, actuators, anthro, hip_width)
    if plant.geometry_source_is_registered():
        _add_visuals(plant, model)
        if contact is not None:
            for side in SIDES:
                for pname, p in model.foot_points().items():
                    p = p + np.array([0, 0, CONTACT_RADIUS])
                    plant.RegisterCollisionGeometry(
                        bodies[f"{side}_foot"], RigidTransform(p),
                        Sphere(CONTACT_RADIUS), f"{side}_{pname}", contact)
    return model


def _fixed(name, body, xyz):
    return FixedOffsetFrame(name, body.body_frame(), RigidTransform(xyz))


def _add_visuals(plant, model: PersonModel) -> None:
    a, b = model.anthro, model.bodies
    rgba = np.array([float(x) for x in SKIN.split()])

    def box(body, name, size, center):
        plant.RegisterVisualGeometry(body, RigidTransform(center), Box(*size),
                                     name, rgba)
    box(b["hat"], "hat", (0.18, 0.30, a.hat.length), [0, 0, a.hat.length / 2])
    for side in SIDES:
        box(b[f"{side}_thigh"], "thigh", (0.12, 0.12, a.thigh.length),
            [0, 0, -a.thigh.length / 2])
        box(b[f"{side}_shank"], "shank", (0.09, 0.09, a.shank.length),
            [0, 0, -a.shank.length / 2])
        box(b[f"{side}_foot"], "foot", (a.heel_back + a.ball_forward, 0.09,
                                        0.6 * a.ankle_height),
            [(a.ball_forward - a.heel_back) / 2, 0, -0.6 * a.ankle_height])


def set_person_gains(model: PersonModel, *, joint_stiffness: float,
                     joint_damping: float, rail_stiffness: float,
                     rail_damping: float, trunk_stiffness: float,
                     trunk_damping: float,
                     leg_gains: dict | None = None) -> None:
    """PD gains (K, D) of every person coordinate (absolute units: joint
    values are already multiplied by body mass), before the plant is
    finalized: D becomes the joint's damping (implicit in SAP), K and D
    are kept in ``model.gains`` for :func:`make_person_pd`. ``leg_gains``:
    {LEG_JOINTS name: (stiffness, damping)} replacing
    ``joint_stiffness``/``joint_damping`` per joint (the phase schedule's
    constant part, person_impedance.py)."""
    gains = {"pelvis_x": (rail_stiffness, rail_damping),
             "pelvis_z": (rail_stiffness, rail_damping),
             "trunk_pitch": (trunk_stiffness, trunk_damping)}
    for c in LEG_JOINTS:
        gains[c] = (joint_stiffness, joint_damping)
    gains.update(leg_gains or {})
    for c, (kp, kd) in gains.items():
        model.joints[c].set_default_damping(float(kd))
    model.gains = {c: (float(gains[c][0]), float(gains[c][1]))
                   for c in PERSON_COORDS}


def person_pd_matrix(model: PersonModel, *, actuator_order: list[str],
                     nq: int, nv: int, position_indices) -> np.ndarray:
    """(9, 18 + nq + nv) map of [q_d, v_d (actuator order); plant state]
    to K (q_d − q) + D v_d in actuator order: the PD law less the joint
    damping −D v, which the plant applies (:func:`set_person_gains`)."""
    qi = np.asarray(position_indices, int)
    n = len(actuator_order)
    m = np.zeros((n, 2 * n + nq + nv))
    for a, name in enumerate(actuator_order):
        kp, kd = model.gains[name]
        m[a, a], m[a, n + a] = kp, kd
        m[a, 2 * n + qi[PERSON_COORDS.index(name)]] = -kp
    return m


def joint_torque_matrix(model: PersonModel, *, actuator_order: list[str],
                        nq: int, nv: int, velocity_indices) -> np.ndarray:
    """(6, 9 + nq + nv) map of [the person's net actuation (actuator
    order); plant state] to the leg joints' torque (LEG_JOINTS order): the
    actuation plus the joint damping −D v the plant applies (at the
    state's velocity, the one the step that produced it used)."""
    vi = np.asarray(velocity_indices, int)
    n = len(actuator_order)
    m = np.zeros((6, n + nq + nv))
    for r, name in enumerate(LEG_JOINTS):
        m[r, actuator_order.index(name)] = 1.0
        m[r, n + nq + vi[PERSON_COORDS.index(name)]] = -model.gains[name][1]
    return m


def make_person_pd(model: PersonModel, *, actuator_order: list[str], nq: int,
                   nv: int, position_indices) -> Diagram:
    """The explicit part of the person's PD law as C++ systems (a
    ``Multiplexer`` and a ``MatrixGain``, :func:`person_pd_matrix`).

    Input ports: desired_state (18, ``actuator_order``), plant_state.
    Output port: pd_torque (9, ``actuator_order``) [N, N m].
    """
    b = DiagramBuilder()
    mux = b.AddNamedSystem("mux", Multiplexer([2 * len(actuator_order),
                                               nq + nv]))
    gain = b.AddNamedSystem("gains", MatrixGain(person_pd_matrix(
        model, actuator_order=actuator_order, nq=nq, nv=nv,
        position_indices=position_indices)))
    b.Connect(mux.get_output_port(), gain.get_input_port())
    b.ExportInput(mux.get_input_port(0), "desired_state")
    b.ExportInput(mux.get_input_port(1), "plant_state")
    b.ExportOutput(gain.get_output_port(), "pd_torque")
    d = b.Build()
    d.set_name("person_pd")
    return d


# ---------------------------------------------------------------- feed-forward
@dc.dataclass
class FeedForward:
    """Inverse dynamics of the person along one stride of the reference."""

    tau: np.ndarray         # (N, 9) generalized forces, PERSON_COORDS order
    grf: np.ndarray         # (N, 2, 2) designed GRF [side][Fx, Fz] on the feet
    com: np.ndarray         # (N, 2) whole-body CoM [x, z]


def load_shares(ref: GaitReference) -> np.ndarray:
    """(N, 2) designed share of the foot load [left, right]; a minimum-jerk
    transfer from the trailing to the leading foot over double support."""
    if ref.motion != "walk":
        st = np.array([float(p.stance[0]) for p in ref.legs])
        return np.tile(st / st.sum(), (len(ref.t), 1))
    ds = ref.stance_fraction - 0.5
    out = np.zeros((len(ref.t), 2))
    for i, p in enumerate(ref.legs):
        phi = p.phase
        w = np.where(phi < ds, s5(phi / ds), 0.0)
        w = np.where((phi >= ds) & (phi < 0.5), 1.0, w)
        w = np.where((phi >= 0.5) & (phi < ref.stance_fraction),
                     1.0 - s5((phi - 0.5) / ds), w)
        out[:, i] = w
    return out


def person_coordinate_map(plant: MultibodyPlant, model: PersonModel):
    """Indices of PERSON_COORDS in the plant's q and v vectors."""
    qi = np.array([model.joints[c].position_start() for c in PERSON_COORDS])
    vi = np.array([model.joints[c].velocity_start() for c in PERSON_COORDS])
    return qi, vi


def design_feedforward(ref: GaitReference, anthro: Anthropometry, *,
                       hip_width: float, rail_weight_support: float,
                       gravity: float = 9.81) -> FeedForward:
    """Feed-forward torques along the reference (module docstring)."""
    plant = MultibodyPlant(0.0)
    model = add_person(plant, anthro, hip_width=hip_width)
    plant.mutable_gravity_field().set_gravity_vector([0, 0, -gravity])
    plant.Finalize()
    ctx = plant.CreateDefaultContext()
    qi, vi = person_coordinate_map(plant, model)
    n = len(ref.t)
    shares = load_shares(ref)
    # The shoe stands on the footplate: the CoP is on the person's sole, at
    # the heel during the heel rocker, rolling to the ball over foot flat
    # and at the ball (over the plate's front edge) during push-off.
    sole_z = ref.ankle_height - anthro.ankle_height
    heel_loc = np.array([-anthro.heel_back, -anthro.ankle_height])
    ball_loc = np.array([anthro.ball_forward, -anthro.ankle_height])
    mass = plant.CalcTotalMass(ctx)
    tau = np.zeros((n, 9))
    grf = np.zeros((n, 2, 2))
    com = np.zeros((n, 2))
    world = plant.world_frame()
    feet = [model.bodies[f"{s}_foot"].body_frame() for s in SIDES]
    q = np.zeros(plant.num_positions())
    v = np.zeros(plant.num_velocities())
    vd = np.zeros(plant.num_velocities())
    for k in range(n):
        q[qi] = ref.q_samples[k]
        v[vi] = ref.v_samples[k]
        vd[vi] = ref.vdot_samples[k]
        plant.SetPositions(ctx, q)
        plant.SetVelocities(ctx, v)
        M = plant.CalcMassMatrix(ctx)
        gen = M @ vd + plant.CalcBiasTerm(ctx) \
            - plant.CalcGravityGeneralizedForces(ctx)
        pc = plant.CalcCenterOfMassPositionInWorld(ctx)
        jc = plant.CalcJacobianCenterOfMassTranslationalVelocity(
            ctx, JacobianWrtVariable.kV, world, world)
        ac = jc @ vd + plant.CalcBiasCenterOfMassTranslationalAcceleration(
            ctx, JacobianWrtVariable.kV, world, world)
        com[k] = pc[[0, 2]]
        fz_total = (1.0 - rail_weight_support) * mass * (gravity + ac[2])
        fx_total = (1.0 - rail_weight_support) * mass * ac[0]
        for i, p in enumerate(ref.legs):
            if shares[k, i] <= 0.0 or not np.all(np.isfinite(p.support[k])):
                continue
            fz = shares[k, i] * fz_total
            if ref.motion == "walk":
                sf = (p.phase[k] - ref.foot_flat_fraction) / (
                    ref.heel_off_fraction - ref.foot_flat_fraction)
                heel = p.ankle[k] + rot(p.pitch[k], heel_loc)
                ball = p.ankle[k] + rot(p.pitch[k], ball_loc)
                cop = heel + s5(sf) * (ball - heel)
                fx = fz * (pc[0] - cop[0]) / max(pc[2] - cop[1], 0.3)
            else:
                lo, hi = p.support[k]
                cop = np.array([np.clip(pc[0], lo, hi), sole_z])
                fx = shares[k, i] * fx_total
            grf[k, i] = [fx, fz]
            # CoP as a point of the foot (world -> foot frame).
            X_WF = plant.CalcRelativeTransform(ctx, world, feet[i])
            p_F = X_WF.inverse() @ np.array([cop[0], X_WF.translation()[1],
                                             cop[1]])
            J = plant.CalcJacobianTranslationalVelocity(
                ctx, JacobianWrtVariable.kV, feet[i], p_F, world, world)
            gen -= J.T @ np.array([fx, 0.0, fz])
        tau[k] = gen[vi]
    return FeedForward(tau, grf, com)
