"""The exo in the station's plant: backpack on a planar joint, drives,
footplates, contact geometry properties.

The backpack's ``PlanarJoint`` (frames turned +90 deg about x) has the
flight coordinates ``[x0, z0, θ0]`` of eq. (9). Drive "compliant" (default):
a rotor body per hip/knee on its own ``<joint>_rotor`` joint with the rotor
inertia and gear ratio (ρ² I_r = 1.87 kg m²), coupled to the link by the
transmission spring-damper ``τ_joint = k (θ_rotor − θ_link) + d (θ̇_rotor −
θ̇_link)`` (a compliant SAP constraint), what the gauge reads
(:func:`transmission_torque_matrix`). "rigid": one body, actuated links.
"no-drive": rotor inertia 0. Footplates carry the shoe (``plate``,
:data:`PLATE_STIFFNESS_FACTOR`). In full: docs/architecture.md.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
from pydrake.geometry import (AddContactMaterial, HalfSpace,
                              ProximityProperties, RoleAssign)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import (FixedOffsetFrame, JointActuatorIndex,
                                    PlanarJoint,
                                    RevoluteJoint, SpatialInertia, UnitInertia)

from exo_drake.dynamics.model import add_exo
from exo_drake.config.params import JOINT_NAMES, ExoParams

EXO_BODIES = ("backpack", "left_thigh", "left_shank", "left_foot",
              "right_thigh", "right_shank", "right_foot")
EXO_COORDS = ("x0", "z0", "theta0") + JOINT_NAMES   # flight coordinates, eq. 9
DRIVE_MODELS = ("compliant", "rigid")
# The footplate is aluminium under a thin tread: far stiffer than a shoe
# sole, so the shoe-plate contact compliance is the sole's (SAP combines
# the two point stiffnesses in series).
PLATE_STIFFNESS_FACTOR = 100.0
# Lever arm [m] and free length of the transmission's distance constraint.
TRANSMISSION_ARM = 0.1
# Rotor bodies carry no inertia of their own (the reflected inertia is the
# actuator's, Table II; the motors' masses are in the Table II link masses):
# a 1 g point on the joint axis keeps the body physical.
_ROTOR_INERTIA = SpatialInertia(1e-3, np.zeros(3),
                                UnitInertia(1e-6, 1e-6, 1e-6))


@dc.dataclass
class ExoModel:
    instance: object
    planar: PlanarJoint
    bodies: dict        # EXO_BODIES -> body
    joints: dict        # left_hip ... right_ankle -> joint
    actuators: dict     # JOINT_NAMES -> JointActuator (on the rotor if compliant)
    drive_on: bool
    drive_model: str = "rigid"
    rotors: dict = dc.field(default_factory=dict)   # JOINT_NAMES -> rotor joint

    @property
    def compliant(self) -> bool:
        """True when the drives are two-mass (rotor joints present)."""
        return bool(self.rotors)

    def drive_joints(self) -> dict:
        """JOINT_NAMES -> the joint the motor turns and the encoder reads:
        the rotor joint (compliant drive) or the link joint (rigid)."""
        if self.rotors:
            return dict(self.rotors)
        return {j: self.joints[j] for j in JOINT_NAMES}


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
                  plate_contact: ProximityProperties | None = None,
                  drive_model: str = "compliant",
                  name: str = "x2") -> ExoModel:
    """Add the exo to ``plant`` (before Finalize) as described above.

    ``contact``: material of the footplates' ground spheres;
    ``plate_contact``: of their top boxes (None: ``contact``).
    """
    if drive_model not in DRIVE_MODELS:
        raise ValueError(f"drive_model: must be one of {DRIVE_MODELS}, got "
                         f"{drive_model!r}")
    compliant = drive_on and drive_model == "compliant"
    inst = add_exo(plant, params, name=name, actuated=not compliant)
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
    rotors = (add_compliant_drives(plant, params, inst, joints)
              if compliant else {})
    actuators = {}
    # DESIGN pitfall: GetJointActuatorIndices(instance) is empty before
    # Finalize -- loop over all actuators and filter by model instance.
    for i in range(plant.num_actuators()):
        act = plant.get_mutable_joint_actuator(JointActuatorIndex(i))
        if act.model_instance() != inst:
            continue
        name_j = act.joint().name().removesuffix("_rotor")
        actuators[name_j] = act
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
    plate = plate_contact if plate_contact is not None else contact
    for side in ("left", "right"):
        for gid in plant.GetCollisionGeometriesForBody(bodies[f"{side}_foot"]):
            assert inspector.GetProximityProperties(gid) is not None
            props = plate if inspector.GetName(gid).endswith("plate") else contact
            scene_graph.AssignRole(source, gid, props, RoleAssign.kReplace)
    return ExoModel(inst, planar, bodies, joints, actuators, drive_on,
                    drive_model if drive_on else "rigid", rotors)


def add_compliant_drives(plant: MultibodyPlant, params: ExoParams, instance,
                         joints: dict) -> dict:
    """The rotor side of each hip/knee drive (module docstring): a rotor
    body on a revolute joint coaxial with the link joint, its actuator, and
    the transmission's torsional spring-damper to the link. Returns
    JOINT_NAMES -> rotor joint."""
    d = params.drive
    k, c = d.transmission_stiffness, d.transmission_damping
    rotors = {}
    for name in JOINT_NAMES:
        link_joint = joints[name]
        body = plant.AddRigidBody(f"{name}_rotor", instance, _ROTOR_INERTIA)
        rj = plant.AddJoint(RevoluteJoint(
            f"{name}_rotor", link_joint.frame_on_parent(), body.body_frame(),
            link_joint.revolute_axis()))
        plant.AddJointActuator(f"{name}_drive", rj,
                               effort_limit=params.limits.torque_max)
        # The transmission as a compliant distance constraint of SAP (so its
        # damping is implicit, stable at any value for the plant step): a
        # spring of free length L0 from a point at radius r on the rotor to
        # the link point a tangent L0 away, so that d = L0 + r (θ_l − θ_r)
        # to first order and the torque on the link is k (θ_r − θ_l) +
        # d (θ̇_r − θ̇_l) with k = k_d r², d = c_d r²
        # (tests/test_station_drive.py checks it against this law).
        r, L0 = TRANSMISSION_ARM, TRANSMISSION_ARM
        plant.AddDistanceConstraint(
            body, [r, 0.0, 0.0], link_joint.child_body(), [r, 0.0, L0], L0,
            k / r ** 2, c / r ** 2)
        rotors[name] = rj
    return rotors


def transmission_torque_matrix(plant: MultibodyPlant, exo: ExoModel,
                               params: ExoParams) -> np.ndarray:
    """(4, nq + nv) map of the plant state to the link-side transmission
    torque k (θ_r − θ_l) + d (θ̇_r − θ̇_l) of each drive [LH, LK, RH, RK]
    (compliant drive; finalized plant)."""
    if not exo.compliant:
        raise ValueError("transmission_torque_matrix: the exo has rigid drives")
    nq = plant.num_positions()
    k = params.drive.transmission_stiffness
    c = params.drive.transmission_damping
    G = np.zeros((4, nq + plant.num_velocities()))
    for i, name in enumerate(JOINT_NAMES):
        r, link = exo.rotors[name], exo.joints[name]
        G[i, r.position_start()] += k
        G[i, link.position_start()] -= k
        G[i, nq + r.velocity_start()] += c
        G[i, nq + link.velocity_start()] -= c
    return G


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


def drive_index_map(plant: MultibodyPlant, exo: ExoModel):
    """Indices into the plant's q and v of the four drive coordinates
    [LH, LK, RH, RK] the motors turn and the encoders read
    (:meth:`ExoModel.drive_joints`: rotors if compliant, else the links)."""
    dj = exo.drive_joints()
    return (np.array([dj[j].position_start() for j in JOINT_NAMES]),
            np.array([dj[j].velocity_start() for j in JOINT_NAMES]))
