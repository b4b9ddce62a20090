"""The station's MultibodyPlant assembled (before any system around it):
the exo fitted to the subject (:func:`fit_params`), the person, the cuffs,
the ground and the contact (:func:`add_station_plant`), and the person's
joints driven towards the reference by their PD law with the feed-forward
(:func:`connect_person`). :func:`exo_drake.station.station.make_station`
wraps it with the drives, sensors and ground truth."""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.geometry import (CollisionFilterDeclaration, GeometrySet,
                              SceneGraphConfig)
from pydrake.multibody.plant import AddMultibodyPlant
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, MatrixGain

from exo_drake.config.params import (ExoParams,
                                     load_params, validate)
from exo_drake.station.anthropometry import Anthropometry, make_anthropometry
from exo_drake.station.cuffs import add_cuffs
from exo_drake.station.exo_plant import (PLATE_STIFFNESS_FACTOR, ExoModel,
                                         add_exo_plant, add_ground,
                                         contact_properties)
from exo_drake.station.gait_design import load_gait_design
from exo_drake.station.gait_reference import PERSON_COORDS, GaitReference
from exo_drake.station.person import (LEG_JOINTS, FeedForward, PersonModel,
                                      add_person, design_feedforward,
                                      make_person_pd, person_coordinate_map,
                                      set_person_gains)
from exo_drake.station.person_impedance import (PhaseImpedance,
                                                gain_trajectory,
                                                legs_to_actuators,
                                                load_impedance,
                                                make_leg_impedance,
                                                actuator_gains,
                                                relaxation_trajectory)
from exo_drake.station.person_learning import make_feedforward_learner
from exo_drake.config.scenario import Scenario
from exo_drake.config.scenario_table import check_time_step


def fit_params(params: ExoParams, anthro: Anthropometry) -> ExoParams:
    """The exo adjusted to the subject: link lengths = the person's segment
    lengths; the footplate under the person's shoe, heel to toe tip (its
    ground contacts under the person's heel and toe tip), its underside one
    plate thickness below the person's sole (anthropometry.py)."""
    g = params.geometry
    g = dc.replace(g,
                   thigh_length=anthro.thigh.length,
                   shank_length=anthro.shank.length,
                   ankle_height=anthro.ankle_height + g.footplate_thickness,
                   heel_back=anthro.heel_back,
                   toe_forward=anthro.toe_forward)
    return validate(dc.replace(params, geometry=g))


def _filter_collisions(plant, scene_graph, exo: ExoModel,
                       person: PersonModel) -> None:
    """The shoes stand in the footplates (as on the X2): the person's sole
    spheres touch only the exo's footplate boxes, the footplates' heel/toe
    spheres only the ground."""
    inspector = scene_graph.model_inspector()

    def geoms(instance):
        return plant.CollectRegisteredGeometries(
            [plant.get_body(i) for i in plant.GetBodyIndices(instance)])
    exo_geoms, person_geoms = geoms(exo.instance), geoms(person.instance)
    plates, spheres = GeometrySet(), GeometrySet()
    for side in ("left", "right"):
        for gid in plant.GetCollisionGeometriesForBody(exo.bodies[f"{side}_foot"]):
            (plates if inspector.GetName(gid).endswith("plate")
             else spheres).Add(gid)
    ground = GeometrySet(plant.GetCollisionGeometriesForBody(plant.world_body()))
    scene_graph.collision_filter_manager().Apply(
        CollisionFilterDeclaration()
        .ExcludeWithin(exo_geoms).ExcludeWithin(person_geoms)
        .ExcludeBetween(person_geoms, ground)
        .ExcludeBetween(person_geoms, spheres)
        .ExcludeBetween(plates, ground))


def _set_default_posture(plant, exo: ExoModel, person: PersonModel, q9):
    for c, val in zip(PERSON_COORDS, q9):
        j = person.joints[c]
        if c in ("pelvis_x", "pelvis_z"):
            j.set_default_translation(val)
        else:
            j.set_default_angle(val)
    exo.planar.set_default_translation([q9[0], q9[1]])
    exo.planar.set_default_rotation(q9[2])
    for name, k in zip(("left_hip", "left_knee", "left_ankle", "right_hip",
                        "right_knee", "right_ankle"), range(3, 9)):
        exo.joints[name].set_default_angle(q9[k])


@dc.dataclass
class StationPlant:
    """The station's MultibodyPlant and what it is built from (before any
    system around it): exo, person, cuffs, ground, contact, the subject-
    fitted parameters, the person's reference and feed-forward."""

    plant: object
    scene_graph: object
    exo: ExoModel
    person: PersonModel
    reference: GaitReference
    feedforward: FeedForward
    params: ExoParams
    anthro: Anthropometry
    cuffs: dict
    impedance: PhaseImpedance | None = None   # person.impedance literature


def point_contact_only() -> SceneGraphConfig:
    """SceneGraph's defaults without the hydroelastic resolution hint that
    it otherwise adds to every proximity geometry: the station's contact is
    point contact only (``contact_model="point"``), and with a resolution
    hint the ground half space is also offered to the deformable-contact
    engine, which does not support half spaces and says so on every run.
    Every other default (friction, dissipation) is unchanged, so is the
    contact."""
    config = SceneGraphConfig()
    config.default_proximity_properties.resolution_hint = None
    return config


def add_station_plant(builder: DiagramBuilder, scenario: Scenario,
                      params: ExoParams | None = None) -> StationPlant:
    """Add the station's plant and scene graph to ``builder`` (finalized,
    default posture on the reference at t = 0, collision filters set).

    ``scenario``: as loaded (validated once by ``load_scenario``); the
    plant is its ``plant_config``, the step checked against the params'
    control period. ``params``: exo parameters before the subject fit
    (default: the scenario's ``params_file`` or models/x2_params.yaml).
    """
    if params is None:
        params = load_params(scenario.params_file or None)
    check_time_step(scenario.time_step, params.control_period)
    sub = scenario.subject
    anthro = make_anthropometry(sub.body_mass, sub.height,
                                thigh_length=sub.thigh_length,
                                shank_length=sub.shank_length)
    params = fit_params(params, anthro)
    design = load_gait_design(scenario.person.gait_file or None)
    ref = GaitReference(anthro, design, speed=scenario.speed,
                        step_time=scenario.step_time,
                        motion=scenario.person.motion,
                        sole_offset=params.geometry.footplate_thickness,
                        toe_forward=params.geometry.toe_forward)
    ff = design_feedforward(ref, anthro, hip_width=params.geometry.hip_width,
                            rail_weight_support=scenario.person.rail_weight_support)

    b = builder
    plant, scene_graph = AddMultibodyPlant(scenario.plant_config,
                                           point_contact_only(), b)
    plant.set_name("plant")
    c = scenario.contact
    tread = contact_properties(friction=c.friction, stiffness=c.stiffness,
                               relaxation_time=c.relaxation_time)
    ground = contact_properties(friction=c.friction, stiffness=1e3 * c.stiffness,
                                relaxation_time=c.relaxation_time)
    sole = contact_properties(friction=c.sole_friction,
                              stiffness=c.sole_stiffness,
                              relaxation_time=c.sole_relaxation_time)
    plate = contact_properties(friction=c.sole_friction,
                               stiffness=PLATE_STIFFNESS_FACTOR * c.sole_stiffness,
                               relaxation_time=c.sole_relaxation_time)
    add_ground(plant, ground)
    exo = add_exo_plant(plant, scene_graph, params,
                        drive_on=scenario.drive == "on",
                        contact=tread, plate_contact=plate,
                        drive_model=scenario.drive_model)
    person = add_person(plant, anthro, hip_width=params.geometry.hip_width,
                        contact=sole)
    p = scenario.person
    m = sub.body_mass
    impedance, leg_gains = None, None
    if p.impedance == "literature":
        impedance = load_impedance(p.impedance_file or None)
        kmin, dmin = actuator_gains(
            impedance, m, p.joint_damping if p.relax_strides > 0 else None)
        leg_gains = {c: (kmin[i], dmin[i]) for i, c in enumerate(LEG_JOINTS)}
    set_person_gains(person, joint_stiffness=p.joint_stiffness * m,
                     joint_damping=p.joint_damping * m,
                     rail_stiffness=p.rail_stiffness,
                     rail_damping=p.rail_damping,
                     trunk_stiffness=p.trunk_stiffness,
                     trunk_damping=p.trunk_damping, leg_gains=leg_gains)
    cuffs = add_cuffs(plant, person, exo, scenario.cuffs, anthro)
    plant.Finalize()
    _set_default_posture(plant, exo, person, ref.evaluate(0.0)[0])
    _filter_collisions(plant, scene_graph, exo, person)
    return StationPlant(plant, scene_graph, exo, person, ref, ff, params,
                        anthro, cuffs, impedance)


def connect_person(b: DiagramBuilder, sp: StationPlant, scenario: Scenario,
                   person_ref, *, period: float | None = None) -> None:
    """The person's actuation: the explicit part of each joint's PD law
    towards the reference's desired state (person.make_person_pd; the
    damping is the joints' own), plus the designed feed-forward, plus
    (``person.impedance: literature``) the phase schedule's torque beyond
    the joints' constant gains (person_impedance.py) and
    (``person.learn_feedforward``, given a control ``period``) the
    feed-forward learnt stride to stride (person_learning.py)."""
    plant, person = sp.plant, sp.person
    p = scenario.person
    m = scenario.subject.body_mass
    order = [n for n, _ in sorted(person.actuators.items(),
                                  key=lambda kv: int(kv[1].index()))]
    qi, vi = person_coordinate_map(plant, person)
    nq, nv = plant.num_positions(), plant.num_velocities()
    pd = b.AddSystem(make_person_pd(person, actuator_order=order, nq=nq,
                                    nv=nv, position_indices=qi))
    b.Connect(person_ref.GetOutputPort("desired_state"),
              pd.GetInputPort("desired_state"))
    b.Connect(plant.get_state_output_port(), pd.GetInputPort("plant_state"))
    parts = [pd.GetOutputPort("pd_torque"),
             person_ref.GetOutputPort("feedforward")]
    learn = p.learn_feedforward and period is not None
    if sp.impedance is not None or learn:
        parts.append(_leg_feedback(b, sp, scenario, person_ref, order, qi, vi,
                                   learn=learn, period=period, body_mass=m))
    total = b.AddNamedSystem("person_actuation", Adder(len(parts), 9))
    for i, port in enumerate(parts):
        b.Connect(port, total.get_input_port(i))
    b.Connect(total.get_output_port(),
              plant.get_actuation_input_port(person.instance))


def _leg_feedback(b: DiagramBuilder, sp: StationPlant, scenario: Scenario,
                  person_ref, order, qi, vi, *, learn: bool,
                  period: float | None, body_mass: float):
    """The leg torques beyond the joints' constant PD (actuator order): the
    literature schedule's rest and the learnt feed-forward."""
    plant, ref, p, m = sp.plant, sp.reference, scenario.person, body_mass
    if sp.impedance is not None:
        gains = [gain_trajectory(ref, sp.impedance, m)]
        if p.relax_strides > 0:
            gains.append(relaxation_trajectory(
                ref, sp.impedance, m, strides=p.relax_strides,
                uniform=(p.joint_stiffness, p.joint_damping)))
        implicit = actuator_gains(
            sp.impedance, m, p.joint_damping if p.relax_strides > 0 else None)
    else:
        gains = np.hstack([np.eye(6) * p.joint_stiffness * m,
                           np.eye(6) * p.joint_damping * m])
        implicit = None
    fb = b.AddSystem(make_leg_impedance(
        actuator_order=order, nq=plant.num_positions(),
        nv=plant.num_velocities(), position_indices=qi, velocity_indices=vi,
        gains=gains, implicit_gains=implicit))
    b.Connect(person_ref.GetOutputPort("desired_state"),
              fb.GetInputPort("desired_state"))
    b.Connect(plant.get_state_output_port(), fb.GetInputPort("plant_state"))
    legs = []
    if implicit is not None:
        legs.append(fb.GetOutputPort("explicit_torque_legs"))
    if learn:
        ilc = b.AddSystem(make_feedforward_learner(
            stride_period=ref.period, period=period,
            learning_gain=p.learning_gain))
        b.Connect(fb.GetOutputPort("feedback_torque"),
                  ilc.GetInputPort("feedback_torque"))
        legs.append(ilc.GetOutputPort("learned_feedforward"))
    leg_sum = b.AddNamedSystem("person_leg_torque", Adder(len(legs), 6))
    for i, port in enumerate(legs):
        b.Connect(port, leg_sum.get_input_port(i))
    to_act = b.AddNamedSystem("person_leg_to_actuators",
                              MatrixGain(legs_to_actuators(order)))
    b.Connect(leg_sum.get_output_port(), to_act.get_input_port())
    return to_act.get_output_port()
