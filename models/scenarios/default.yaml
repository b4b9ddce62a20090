# Default simulated trial (exo_drake.config.scenario.Scenario): the paper's
# transparency condition (Section IV-A) -- WECC, zero desired interaction
# torque, drives on, treadmill 1.1 km/h, heel strikes on a 40 bpm metronome,
# the cohort-mean subject. Override any field with --set key=value
# (e.g. --set subject=light --set drive=no-drive --set controller.mode=haptic
# --set plant_config.time_step=0.001; the shorthands controller=, mode=,
# time_step= of exo_drake.config.scenario also work).
subject:
  name: mean
  body_mass: 71.6
  height: 1.74
  thigh_length: 0.426
  shank_length: 0.428
# The controller (exo_drake.config.controller.ControllerConfig).
controller:
  kind: wecc
  mode: transparent
  form: fused
  observer: false
  use_horizontal_grf: true
  solver: osqp
  include_rotor_inertia: true
  haptic_filter_order: 1
  estimator:
    method: bounded
    inertia: none
    acceleration_cutoff_hz: 10.0
    foot_forces: plates
    inertia_gain: 1.0
  double_stance: blended
  closed_chain:
    double_stance_mass_scale: 0.3
    effort_weight: 0.05
    rock_threshold: 0.003
    contact_share: 0.25
    contact_weight: 10000.0
    friction: 0.8
    ground_max: 3000.0
drive: 'on'
drive_model: compliant
speed_kmh: 1.1
step_time: 1.5
duration: 10.0
seed: 0
sensors:
  torque_noise_std: 0.0
  torque_quantise: true
  imu_pitch_noise_std: 0.0
  imu_rate_noise_std: 0.0
  imu_pitch_bias: 0.0
  imu_rate_bias: 0.0
  grf_mode: force_plate
  grf_noise_std: 0.0
  load_cells:
    enabled: false
    range_n: 2000.0
    accuracy: 0.005
    crosstalk: 0.01
    noise_std: 2.0
cuffs:
  trunk_brace:
    stiffness: 20000.0
    damping: 400.0
    torsional_stiffness: 1600.0
    torsional_damping: 32.0
    position: 0.2
  thigh:
    stiffness: 5000.0
    damping: 100.0
    torsional_stiffness: 5.0
    torsional_damping: 0.1
    position: 0.5
  shank:
    stiffness: 5000.0
    damping: 100.0
    torsional_stiffness: 5.0
    torsional_damping: 0.1
    position: 0.5
  foot_strap:
    stiffness: 10000.0
    damping: 200.0
    torsional_stiffness: 100.0
    torsional_damping: 2.0
    position: 0.05
person:
  motion: walk
  joint_stiffness: 6.0
  joint_damping: 0.3
  rail_stiffness: 50000.0
  rail_damping: 5000.0
  trunk_stiffness: 5000.0
  trunk_damping: 500.0
  rail_weight_support: 0.1
  gait_file: ''
  # uniform: joint_stiffness/joint_damping on every leg joint; literature:
  # stance/swing values of models/person_impedance.yaml (sourced there).
  impedance: uniform
  impedance_file: ''
  relax_strides: 3.0
  learn_feedforward: false
  learning_gain: 0.5
contact:
  friction: 0.8
  stiffness: 200000.0
  relaxation_time: 0.01
  sole_friction: 0.8
  sole_stiffness: 100000.0
  sole_relaxation_time: 0.01
params_file: ''
# Drake's MultibodyPlantConfig. Plant step: 1.5 ms keeps the closed-loop
# metrics within 5% of 0.75 ms (tests/test_time_step.py); 3 ms does not
# (docs/performance.md). SAP point contact; the per-point stiffness, friction
# and relaxation time are `contact` above.
plant_config:
  time_step: 0.0015
  use_sampled_output_ports: true
  penetration_allowance: 0.001
  stiction_tolerance: 0.0001
  contact_model: point
  discrete_contact_approximation: sap
  sap_near_rigid_threshold: 1.0
  contact_surface_representation: polygon
  adjacent_bodies_collision_filters: true
# Drake's SimulatorConfig (`simulate`; Drake's defaults: the plant is discrete).
simulator_config:
  integration_scheme: runge_kutta3
  max_step_size: 0.1
  accuracy: 0.0001
  use_error_control: true
  start_time: 0.0
  target_realtime_rate: 0.0
  publish_every_time_step: false
# Drake's DrakeLcmParams: the bus of `hardware` / `sim-hardware` (--lcm-url
# overrides it).
lcm_buses:
  default:
    lcm_url: memq://null
    channel_suffix: ''
    defer_initialization: false
# Drake's VisualizationConfig: what Meshcat shows with --meshcat / --record.
visualization:
  lcm_bus: default
  publish_period: 0.015625
  publish_illustration: true
  default_illustration_color:
    rgba: [0.9, 0.9, 0.9, 1.0]
  publish_proximity: false
  default_proximity_color:
    rgba: [0.8, 0.0, 0.0, 1.0]
  initial_proximity_alpha: 0.5
  publish_contacts: false
  publish_inertia: false
  enable_meshcat_creation: true
  delete_on_initialization_event: true
  enable_alpha_sliders: false
