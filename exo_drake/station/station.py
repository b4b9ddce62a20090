"""The simulation station: exo + simulated person + cuffs + ground + drives
+ sensors, one Diagram with the port contract of ``exo_drake.ports``::

    station = make_station(scenario[, builder=b])
    station.set_initial_state(root_context)           # before Initialize()

.. pydrake_system::

    name: station
    input_ports:
    - motor_torque
    output_ports:
    - SENSOR_PORTS (7, sampled at the control period)
    - tau_int_true, tau_int_joint_true, tau_int_fly_true, alpha_true
    - cuff_wrench, grf_true, shoe_wrench
    - human_joint_torque, human_q
    - motor_torque_applied, friction_torque, joint_torque_link
    - reference_phase, reference_stance
    - plant_state, contact_results, query_object

``motor_torque`` (4) [Nm, LH LK RH RK]; sizes and units of every output:
docs/architecture.md, "Simulation station, ...". Give the controller
``station.params`` (the exo fitted to the subject, Section IV).
"""

from __future__ import annotations

import dataclasses as dc
from fractions import Fraction

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Demultiplexer, MatrixGain, Multiplexer

from exo_drake.dynamics.whole_body import WholeBodyDynamics
from exo_drake.config.params import (GRAVITY, JOINT_NAMES, ExoParams)
from exo_drake.ports import COMMAND_PORT, LOAD_CELL_PORTS, SENSOR_PORTS
from exo_drake.station.anthropometry import Anthropometry
from exo_drake.station.truth_kernels import TRUTH_PORTS
from exo_drake.station.cuffs import CuffGroundTruth
from exo_drake.station.drive import make_drive
from exo_drake.station.exo_plant import (PLATE_STIFFNESS_FACTOR, ExoModel,
                                         drive_index_map,
                                         exo_index_map,
                                         transmission_torque_matrix)
from exo_drake.station.gait_reference import PERSON_COORDS, GaitReference
from exo_drake.station.person import (LEG_JOINTS, FeedForward, PersonModel,
                                      joint_torque_matrix, load_shares,
                                      person_coordinate_map)
from exo_drake.station.person_reference import make_person_reference
from exo_drake.station.load_cells import LoadCellModel
from exo_drake.station.rigid_gauge import RigidGaugeWindow
from exo_drake.config.scenario import Scenario
from exo_drake.station.contact_totals import (ContactTotals,
                                              contact_message_system)
from exo_drake.station.sensors import GRF_SLICE, SensorSampler
from exo_drake.station.assembly import (add_station_plant,
                                        connect_person)


@dc.dataclass
class Station:
    """The built station and handles to its parts."""

    diagram: object
    plant: object
    scene_graph: object
    exo: ExoModel
    person: PersonModel
    reference: GaitReference
    feedforward: FeedForward
    scenario: Scenario
    params: ExoParams
    anthro: Anthropometry
    cuffs: dict
    truth: CuffGroundTruth     # the ground truth the sensor sampler holds
    load_cells: LoadCellModel  # the load cells' errors (present or not)
    sensors_at_tick: bool = False   # the sampler at t_k (sensors.py)

    def initial_person_state(self, t: float = 0.0):
        """Reference (q, v) of the 9 person coordinates at time t."""
        q, v, _ = self.reference.evaluate(t)
        return q, v

    def set_initial_state(self, root_context, t: float | None = None) -> None:
        """Consistent start: person on its reference at time t (default: the
        context time), exo joints (and rotors) equal to the person's,
        backpack on the HAT frame, so the footplates are on the ground, the
        shoes on the plates and the cuffs unstretched."""
        plant = self.plant
        ctx = plant.GetMyMutableContextFromRoot(root_context)
        t = ctx.get_time() if t is None else t
        q9, v9 = self.initial_person_state(t)
        q = plant.GetPositions(ctx).copy()
        v = np.zeros(plant.num_velocities())
        qi, vi = person_coordinate_map(plant, self.person)
        q[qi], v[vi] = q9, v9
        eq, ev, aq, av = exo_index_map(plant, self.exo)
        # Flight coords [x0, z0, θ0, LH, LK, RH, RK] <- person's pelvis/joints.
        src = [0, 1, 2, 3, 4, 6, 7]
        q[eq], v[ev] = q9[src], v9[src]
        q[aq], v[av] = q9[[5, 8]], v9[[5, 8]]
        if self.exo.compliant:   # springs carrying the holding torque
            dq, dv = drive_index_map(plant, self.exo)
            k = self.params.drive.transmission_stiffness
            q[dq] = q[eq[3:]] + self.holding_torque(t) / k
            v[dv] = v[ev[3:]]
        # Pre-load the contacts by their static deflection so the ground
        # carries the weight from the first sample: with zero penetration
        # the force plates would read 0 N at t = 0 and the gait state
        # machine would start in flight (and then hold it for its 150 ms
        # debounce). Point contact: F = k delta; the four footplate spheres
        # share the supported weight (person + exo), the four shoe contacts
        # the person's.
        d_ground, d_shoe = self.static_deflection()
        q[eq[1]] -= d_ground
        q[qi[1]] -= d_ground + d_shoe
        plant.SetPositions(ctx, q)
        plant.SetVelocities(ctx, v)
        # Drake's sampled contact results are empty before the plant's
        # first step, so the force plates are not sampled at initialization
        # (sensors.SensorSampler): they start at the static load.
        sensors = self.diagram.GetSubsystemByName("sensors")
        sample = sensors.GetMyMutableContextFromRoot(
            root_context).get_mutable_discrete_state(0)
        value = sample.CopyToVector()
        value[GRF_SLICE] = self.initial_grf(t)
        sample.SetFromVector(value)
        if self.load_cells.present:   # the load cells likewise (load_cells.py)
            cells = sensors.GetMyMutableContextFromRoot(
                root_context).get_mutable_discrete_state(2)
            cells.SetFromVector(self.initial_load_cells(t))

    def take_sample(self, root_context) -> None:
        """Set the sensor sampler's state in ``root_context`` to what its
        update at the context's time stores (SensorSampler.sample_now): for
        a sampler at the tick, on a clone of the context at a tick, the
        tick's own sample, which its update has not taken yet."""
        sensors = self.diagram.GetSubsystemByName("sensors")
        ctx = sensors.GetMyMutableContextFromRoot(root_context)
        ctx.get_mutable_discrete_state().SetFrom(sensors.sample_now(ctx))

    def holding_torque(self, t: float = 0.0) -> np.ndarray:
        """[LH, LK, RH, RK] joint torques [Nm] that hold the exo still in
        the initial posture at time t with no load on the cuffs: the joint
        rows of g in the eq. 4-8 stance model (double stance blended by
        the initial GRF shares, :meth:`initial_grf`, as eq. 8). The trial
        starts as on the rig: the person stands in the powered exo, whose
        transparent control already carries the exo's weight, so the
        compliant drive's springs start wound by this torque (on unloaded
        springs nothing held the links during the first tick, and the
        first command was at the 80 Nm limit on two joints).
        The backpack-pitch row stays with the trunk brace."""
        q9, _ = self.initial_person_state(t)
        q5 = q9[[2, 3, 4, 6, 7]]     # [θ0, LH, LK, RH, RK] (sensor order)
        f = self.initial_grf(t)
        alpha = f[1] / (f[1] + f[3]) if f[1] + f[3] > 0 else 0.5
        dyn = WholeBodyDynamics(self.params).double_stance(
            float(alpha), q5, np.zeros(5))
        return np.asarray(dyn.g[1:], float)

    def initial_grf(self, t: float = 0.0) -> np.ndarray:
        """[F_lx, F_lz, F_rx, F_rz] [N] of the initial posture at time t:
        the rail-unsupported weight (person + exo) split by the reference's
        load shares (person.load_shares), no horizontal force; insole mode
        reads the same vertical forces."""
        ref = self.reference
        shares = load_shares(ref)
        k = int(round((t % ref.period) / ref.period * len(ref.t))) % len(ref.t)
        sl, sr = shares[k]
        if sl + sr <= 0.0:
            sl = sr = 0.5
        sc = self.scenario
        w = GRAVITY * (self.params.exo_mass + (1.0 - sc.person.rail_weight_support)
                       * sc.subject.body_mass)
        return np.array([0.0, w * sl / (sl + sr), 0.0, w * sr / (sl + sr)])

    def initial_load_cells(self, t: float = 0.0) -> np.ndarray:
        """[L_lx, L_lz, L_rx, L_rz] [N] of the initial posture at time t:
        the person's rail-unsupported weight on the two footplates, split
        as :meth:`initial_grf` splits the load (downward: negative)."""
        f = self.initial_grf(t)
        sc = self.scenario
        w = GRAVITY * (1.0 - sc.person.rail_weight_support) * sc.subject.body_mass
        tot = f[1] + f[3]
        return np.array([0.0, -w * f[1] / tot, 0.0, -w * f[3] / tot])

    def static_deflection(self) -> tuple[float, float]:
        """Penetrations [m] that carry the rail-unsupported weight: the
        footplates' into the ground (person + exo on 4 points) and the
        shoes' into the plates (the person on 4 points; sole and plate
        stiffness in series)."""
        sc = self.scenario
        person = (1.0 - sc.person.rail_weight_support) * sc.subject.body_mass
        c = sc.contact
        k_shoe = c.sole_stiffness / (1.0 + 1.0 / PLATE_STIFFNESS_FACTOR)
        return (GRAVITY * (self.params.exo_mass + person) / (4.0 * c.stiffness),
                GRAVITY * person / (4.0 * k_shoe))


def _split(b: DiagramBuilder, name: str, port, sizes: dict[str, int]
           ) -> dict:
    """A C++ ``Demultiplexer`` named ``name`` splitting ``port`` into
    ``sizes`` (name -> size, in order); returns name -> output port."""
    demux = b.AddNamedSystem(name, Demultiplexer(list(sizes.values())))
    b.Connect(port, demux.get_input_port())
    return {n: demux.get_output_port(i) for i, n in enumerate(sizes)}


def sensors_at_tick(period: float, time_step: float) -> bool:
    """Whether every control tick k·``period`` is a plant step (r·k)·h as
    a double, r ≥ 2: the period's double is exactly r times the step's (then
    both products are one real number, rounded once), as at 1.5, 1, 0.75 or
    0.5 ms for a 3 ms period, not at 0.6 or 0.2 ms."""
    r = round(period / time_step)
    return r >= 2 and Fraction(period) == r * Fraction(time_step)


def make_station(scenario: Scenario, params: ExoParams | None = None, *,
                 builder: DiagramBuilder | None = None,
                 sample_at_tick: bool = False) -> Station:
    """Build the station Diagram for ``scenario`` (see module doc).

    ``params``: exo parameters before the subject fit (default: the
    scenario's ``params_file`` or models/x2_params.yaml). The footplates'
    load cells are ``scenario.sensors.load_cells`` (station/load_cells.py;
    without them the ``load_cell_*`` ports read NaN). ``sample_at_tick``:
    the sensors sampled at each tick beside the plant's step where the
    step allows (:func:`sensors_at_tick`; ``Station.sensors_at_tick``
    says), else half a plant step before it; a log at the tick then holds
    the previous tick's sample (runs/simulation.py moves it back). The
    default, for the robot simulated behind LCM or CAN, whose gate reads
    the encoders between ticks.
    """
    b = DiagramBuilder()
    sp = add_station_plant(b, scenario, params)
    plant, scene_graph, exo, person = sp.plant, sp.scene_graph, sp.exo, sp.person
    ref, ff, params, anthro, cuffs = (sp.reference, sp.feedforward, sp.params,
                                      sp.anthro, sp.cuffs)
    period = params.control_period
    drive_on = scenario.drive == "on"

    nq, nv = plant.num_positions(), plant.num_velocities()
    eq, ev, _, _ = exo_index_map(plant, exo)
    dq, dv = drive_index_map(plant, exo)
    # Exo actuation order: increasing JointActuatorIndex within the instance.
    acts = sorted(exo.actuators.items(), key=lambda kv: int(kv[1].index()))
    order = [JOINT_NAMES.index(name) for name, _ in acts]

    # Person: reference + feed-forward into the PD actuators (C++
    # trajectory sources, person_reference.py).
    p_order = sorted(person.actuators.items(), key=lambda kv: int(kv[1].index()))
    p_names = [name for name, _ in p_order]
    person_ref = b.AddSystem(make_person_reference(ref, ff,
                                                   actuator_order=p_names))
    connect_person(b, sp, scenario, person_ref, period=period)
    # The person's leg joint torques: the actuation plus the joints' own
    # damping (person.py).
    qi_person, vi_person = person_coordinate_map(plant, person)
    torque_in = b.AddNamedSystem("human_torque_inputs",
                                 Multiplexer([9, nq + nv]))
    b.Connect(plant.get_net_actuation_output_port(person.instance),
              torque_in.get_input_port(0))
    b.Connect(plant.get_state_output_port(), torque_in.get_input_port(1))
    human = b.AddNamedSystem("human_joint_torque", MatrixGain(
        joint_torque_matrix(person, actuator_order=p_names, nq=nq, nv=nv,
                            velocity_indices=vi_person)))
    b.Connect(torque_in.get_output_port(), human.get_input_port())
    # The person's leg joint angles, same order (Fig. 12).
    sel_q = np.zeros((6, nq + nv))
    for r, name in enumerate(LEG_JOINTS):
        sel_q[r, qi_person[PERSON_COORDS.index(name)]] = 1.0
    human_q = b.AddNamedSystem("human_q", MatrixGain(sel_q))
    b.Connect(plant.get_state_output_port(), human_q.get_input_port())

    # Drives: saturation and gear friction on the drive coordinates (C++
    # primitives, drive.py).
    drive = b.AddSystem(make_drive(
        params, drive_on=drive_on, nq=nq, nv=nv, velocity_indices=dv,
        actuator_order=order))
    b.Connect(plant.get_state_output_port(), drive.GetInputPort("plant_state"))
    b.Connect(drive.GetOutputPort("actuation"),
              plant.get_actuation_input_port(exo.instance))
    b.Connect(drive.GetOutputPort("generalized_force"),
              plant.get_applied_generalized_force_input_port())
    # The torque in the gauged link section: the compliant drive's
    # transmission torque (a linear map of the state), or the rigid drive's
    # τ_motor − τ_fric − I_r q̈; either as the gauge's integrating converter
    # reads it, the mean over its sample period (sensors.py).
    window = int(round(period / scenario.time_step))
    if exo.compliant:
        transmission = b.AddNamedSystem("transmission_torque", MatrixGain(
            transmission_torque_matrix(plant, exo, params)))
        b.Connect(plant.get_state_output_port(), transmission.get_input_port())
        link_torque_out = transmission.get_output_port()
    else:
        i_r = params.drive.apparent_inertia if drive_on else 0.0
        link_torque = b.AddNamedSystem("link_torque", RigidGaugeWindow(
            nq=nq, nv=nv, velocity_indices=ev[3:], reflected_inertia=i_r,
            time_step=scenario.time_step, window_steps=window))
        b.Connect(drive.GetOutputPort("motor_torque_applied"),
                  link_torque.GetInputPort("motor_torque_applied"))
        b.Connect(drive.GetOutputPort("friction_torque"),
                  link_torque.GetInputPort("friction_torque"))
        b.Connect(plant.get_state_output_port(),
                  link_torque.GetInputPort("plant_state"))
        link_torque_out = link_torque.GetOutputPort("joint_torque_link")

    # Sensors (sampled at the control period, half a plant step before each
    # controller tick, after the plant's step one step before it, or at the
    # tick on the context before its step: a one-tick loop delay either
    # way, sensors.py "Timing"). The encoders are on the motors: they read
    # the drive coordinates.
    se = scenario.sensors
    at_tick = sample_at_tick and sensors_at_tick(period, scenario.time_step)
    lead = (0.5 * scenario.time_step
            if scenario.time_step < period - 1e-12 and not at_tick else 0.0)
    contact = ContactTotals(
        plant, left_bodies=[exo.bodies["left_foot"]],
        right_bodies=[exo.bodies["right_foot"]],
        plates=[exo.bodies[f"{s}_foot"] for s in ("left", "right")],
        shoes=[person.bodies[f"{s}_foot"] for s in ("left", "right")])
    truth = CuffGroundTruth(plant, exo, person, cuffs,
                            flight_velocity_indices=ev)
    cells = LoadCellModel.from_options(se.load_cells, seed=scenario.seed)
    sensors = b.AddNamedSystem("sensors", SensorSampler(
        params, contact, period=period, nq=nq, nv=nv, position_indices=dq,
        velocity_indices=dv, pitch_index=int(eq[2]), rate_index=int(ev[2]),
        options=se, seed=scenario.seed, offset=lead, truth=truth,
        load_cells=cells, at_tick=at_tick))
    b.Connect(plant.get_state_output_port(),
              sensors.GetInputPort("plant_state"))
    b.Connect(link_torque_out, sensors.GetInputPort("joint_torque_link"))
    # The contact results as one message (C++), summed by one kernel.
    message = b.AddNamedSystem("contact_message",
                               contact_message_system(plant))
    b.Connect(plant.get_contact_results_output_port(),
              message.get_contact_result_input_port())
    b.Connect(message.get_lcm_message_output_port(),
              sensors.GetInputPort("contact_message"))
    sensor_out = _split(b, "sensor_ports", sensors.GetOutputPort("samples"),
                        SENSOR_PORTS)
    # Ground truth, sampled with the sensors on the same state (cuffs.py).
    truth_out = _split(b, "truth_ports", sensors.GetOutputPort("truth"),
                       TRUTH_PORTS)
    cell_out = _split(b, "load_cell_ports", sensors.GetOutputPort("load_cells"),
                      LOAD_CELL_PORTS)

    # Exports.
    b.ExportInput(drive.GetInputPort("motor_torque"), COMMAND_PORT[0])
    for name in SENSOR_PORTS:
        b.ExportOutput(sensor_out[name], name)
    for name in TRUTH_PORTS:
        b.ExportOutput(truth_out[name], name)
    for name in LOAD_CELL_PORTS:
        b.ExportOutput(cell_out[name], name)
    b.ExportOutput(human.get_output_port(), "human_joint_torque")
    b.ExportOutput(human_q.get_output_port(), "human_q")
    b.ExportOutput(drive.GetOutputPort("motor_torque_applied"),
                   "motor_torque_applied")
    b.ExportOutput(drive.GetOutputPort("friction_torque"), "friction_torque")
    b.ExportOutput(link_torque_out, "joint_torque_link")
    b.ExportOutput(person_ref.GetOutputPort("reference_phase"),
                   "reference_phase")
    b.ExportOutput(person_ref.GetOutputPort("reference_stance"),
                   "reference_stance")
    b.ExportOutput(plant.get_state_output_port(), "plant_state")
    b.ExportOutput(plant.get_contact_results_output_port(), "contact_results")
    b.ExportOutput(scene_graph.get_query_output_port(), "query_object")
    diagram = b.Build()
    diagram.set_name("station")
    if builder is not None:
        builder.AddSystem(diagram)
    return Station(diagram, plant, scene_graph, exo, person, ref, ff,
                   scenario, params, anthro, cuffs, truth, cells, at_tick)
