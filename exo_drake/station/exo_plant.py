"""The exo in the station's plant: backpack on a planar joint, drives,
contact geometry properties.

* ``exo_drake.model.add_exo`` parses the X2 (hips/knees actuated, passive
  ankles, heel/toe spheres). The backpack gets a ``PlanarJoint`` to the
  world; both of its frames are turned +90 deg about x so the joint's x-y
  plane is the world's x-z plane (DESIGN pitfall): its coordinates are
  ``[x0, z0, θ0]`` of the hip axis, θ0 about world -y (positive = reclining,
  DESIGN sign), exactly the flight coordinates of eq. (9).
* Drive on: each hip/knee ``JointActuator`` gets the rotor inertia and gear
  ratio (Table II), so Drake adds the reflected inertia ``ρ² I_r = 1.87 kg
  m²`` to the mass matrix (and SAP treats it implicitly). Drive
  "no-drive" (the paper's passive exo): rotor inertia 0; the drive model
  then applies no friction and no torque.
* Heel/toe spheres get the scenario's contact material (friction, point
  stiffness, SAP relaxation time); the ground is a half space.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
from pydrake.geometry import (AddContactMaterial, HalfSpace,
                              ProximityProperties, RoleAssign)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame, PlanarJoint

from exo_drake.model import add_exo
from exo_drake.params import JOINT_NAMES, ExoParams

EXO_BODIES = ("backpack", "left_thigh", "left_shank", "left_foot",
              "right_thigh", "right_shank", "right_foot")
EXO_COORDS = ("x0", "z0", "theta0") + JOINT_NAMES   # flight coordinates, eq. 9


@dc.dataclass
class ExoModel:
    instance: object
    planar: PlanarJoint
    bodies: dict        # EXO_BODIES -> body
    joints: dict        # left_hip ... right_ankle -> joint
    actuators: dict     # JOINT_NAMES -> JointActuator
    drive_on: bool


def contact_properties(*, friction: float, stiffness: float,
                       relaxation_time: float) -> ProximityProperties:
    props = ProximityProperties()
    AddContactMaterial(dissipation=None, point_stiffness=stiffness,
                       friction=CoulombFriction(friction, friction),
                       properties=props)
    props.AddProperty("material", "relaxation_time", relaxation_time)
    return props


def add_ground(plant: MultibodyPlant, props: ProximityProperties) -> None:
    """Half space z <= 0 (the treadmill belt / floor)."""
    plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform(),
                                    HalfSpace(), "ground", props)


def add_exo_plant(plant: MultibodyPlant, scene_graph, params: ExoParams, *,
                  drive_on: bool, contact: ProximityProperties,
                  name: str = "x2") -> ExoModel:
    """Add the exo to ``plant`` (before Finalize) as described above."""
    inst = add_exo(plant, params, name=name)
    bodies = {b: plant.GetBodyByName(b, inst) for b in EXO_BODIES}
    X = RigidTransform(RotationMatrix.MakeXRotation(math.pi / 2))
    f_world = plant.AddFrame(FixedOffsetFrame("x2_planar_F",
                                              plant.world_frame(), X))
    f_pack = plant.AddFrame(FixedOffsetFrame(
        "x2_planar_M", bodies["backpack"].body_frame(), X))
    planar = plant.AddJoint(PlanarJoint("backpack_planar", f_world, f_pack,
                                        damping=np.zeros(3)))
    joints = {j: plant.GetJointByName(j, inst) for j in
              ("left_hip", "left_knee", "left_ankle", "right_hip",
               "right_knee", "right_ankle")}
    actuators = {}
    # DESIGN pitfall: GetJointActuatorIndices(instance) is empty before
    # Finalize -- loop over all actuators and filter by model instance.
    from pydrake.multibody.tree import JointActuatorIndex
    for i in range(plant.num_actuators()):
        act = plant.get_mutable_joint_actuator(JointActuatorIndex(i))
        if act.model_instance() != inst:
            continue
        actuators[act.joint().name()] = act
        if drive_on:
            act.set_default_rotor_inertia(params.drive.rotor_inertia)
            act.set_default_gear_ratio(params.drive.gear_ratio)
        else:
            act.set_default_rotor_inertia(0.0)
            act.set_default_gear_ratio(1.0)
    missing = set(JOINT_NAMES) - set(actuators)
    if missing:
        raise RuntimeError(f"exo model has no actuators on {sorted(missing)}")
    source = plant.get_source_id()
    inspector = scene_graph.model_inspector()
    for side in ("left", "right"):
        for gid in plant.GetCollisionGeometriesForBody(bodies[f"{side}_foot"]):
            assert inspector.GetProximityProperties(gid) is not None
            scene_graph.AssignRole(source, gid, contact, RoleAssign.kReplace)
    return ExoModel(inst, planar, bodies, joints, actuators, drive_on)


def set_exo_posture(plant: MultibodyPlant, exo: ExoModel, context, *,
                    x0: float, z0: float, theta0: float,
                    joints: dict[str, float],
                    velocities: dict[str, float] | None = None) -> None:
    """Set the exo's planar joint and joint angles (and rates) in a plant
    context. ``velocities`` keys: "x0", "z0", "theta0" and joint names."""
    exo.planar.set_translation(context, [x0, z0])
    exo.planar.set_rotation(context, theta0)
    for name, val in joints.items():
        exo.joints[name].set_angle(context, val)
    if velocities:
        exo.planar.set_translational_velocity(
            context, [velocities.get("x0", 0.0), velocities.get("z0", 0.0)])
        exo.planar.set_angular_velocity(context, velocities.get("theta0", 0.0))
        for name in exo.joints:
            if name in velocities:
                exo.joints[name].set_angular_rate(context, velocities[name])


def exo_index_map(plant: MultibodyPlant, exo: ExoModel):
    """Indices into the plant's q and v of the 7 flight coordinates
    [x0, z0, θ0, LH, LK, RH, RK] (planar joint: q = [x, y, θ],
    v = [vx, vy, ω] in its rotated frame = world x, z and rotation about
    world -y) and of the two ankles."""
    qp, vp = exo.planar.position_start(), exo.planar.velocity_start()
    qi = [qp, qp + 1, qp + 2] + [exo.joints[j].position_start()
                                 for j in JOINT_NAMES]
    vi = [vp, vp + 1, vp + 2] + [exo.joints[j].velocity_start()
                                 for j in JOINT_NAMES]
    ankles_q = [exo.joints[f"{s}_ankle"].position_start()
                for s in ("left", "right")]
    ankles_v = [exo.joints[f"{s}_ankle"].velocity_start()
                for s in ("left", "right")]
    return np.array(qi), np.array(vi), np.array(ankles_q), np.array(ankles_v)
