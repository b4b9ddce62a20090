# ExoMotus-X2 parameters for exo_drake (loaded by exo_drake.config.params.load_params).
# Paper: Kucuktabak et al., "Haptic Transparency and Interaction Force Control
# for a Lower Limb Exoskeleton", IEEE T-RO 2024. Joint order of every list:
# [left hip, left knee, right hip, right knee].
inertials:
  # Table II: masses [kg], inertias about the CoM (sagittal axis) [kg m^2].
  # CoM offsets [m]: authors' public X2 config (backpack offsets provisional).
  backpack: {mass: 10.3, inertia: 0.201, com_up: 0.25, com_forward: -0.10}
  upper_thigh: {mass: 0.7, inertia: 0.002197, com_offset: 0.0811}     # from hip
  lower_thigh: {mass: 2.14, inertia: 0.005901, com_offset: 0.05564}   # from knee
  upper_shank: {mass: 0.64, inertia: 0.002346, com_offset: 0.0908}    # from knee
  lower_shank: {mass: 0.47, inertia: 0.0007941, com_offset: 0.0562}   # from ankle
  foot: {mass: 1.25, inertia: 0.004441, com_offset: 0.08834}          # from ankle
geometry:
  thigh_length: 0.39   # authors' X2 config; adjusted per subject (Section IV)
  shank_length: 0.40   # authors' X2 config
  hip_width: 0.40      # visual only (planar model)
  ankle_height: 0.08   # foot contact geometry (simulation)
  heel_back: 0.06
  toe_forward: 0.18
  footplate_thickness: 0.012   # shoe rests on its top, its tread on the ground (estimate)
drive:
  gear_ratio: 122.5          # Section II-A
  rotor_inertia: 1.246e-4    # Table II (apparent 1.87 kg m^2)
  coulomb: [5.01, 4.30, 3.26, 4.45]  # Table III c0 [Nm]; table order LH, RH, LK, RK
  viscous: [4.58, 3.25, 4.67, 5.16]  # Table III c1 [Nm s]
  sign_band: 0.05            # tanh band of the friction compensation [rad/s]
  # Compliance between the rotor side and the strain-gauged link (link-side
  # units; simulated compliant drive). Stated estimates, see params.Drive:
  # harmonic-gear order of magnitude (Harmonic Drive engineering data
  # 1018854 sec. 4.2 example: K1 = 6.7e4 Nm/rad) softened by the belt and the
  # gauged link section; damping ratio 0.5 against a locked link (the X2
  # ran Table IV's masses stably; this model needs >= 0.3 for that).
  transmission_stiffness: 3.0e4   # Nm/rad
  transmission_damping: 237.0     # Nm s/rad
limits:
  torque_max: 80.0     # Section II-A / eq. 25
  power_max: 100.0     # eq. 26
  velocity_max: 3.0    # eq. 27
  velocity_peak: 3.2   # Section II-A
  hip_min_deg: -40.0   # X2 joint ranges (DESIGN.md)
  hip_max_deg: 120.0
  knee_min_deg: -120.0
  knee_max_deg: 0.0
plausibility:              # sensor ranges and robot-side shutdowns (params.Plausibility)
  enabled: true
  angle_margin_deg: 5.0        # beyond the joint ranges above: encoder offset, end-stop compliance
  joint_speed_shutdown: 4.5    # rad/s, CORC config/x2_params.yaml max_velocity (hardware peak 3.2)
  drive_torque_shutdown: 100.0 # Nm, CORC max_torque (drive torque, X2Robot::safetyCheck)
  joint_torque_max: 100.0      # Nm, gauge: 80 Nm drive + ~5 Nm friction; beyond = end stop or fault
  joint_torque_rate_max: 2.0e4 # Nm/s: full-scale step through the transmission, locked link: 59.5 Nm / 3 ms
  pitch_max: 1.2               # rad (69 deg): fallen, or the IMU is wrong
  pitch_rate_max: 4.0          # rad/s: a rigid body toppling from upright reaches 3.3 rad/s at pitch_max
  grf_vertical_max: 3400.0     # N, 2 x (150 kg person + 22 kg exo) x g per foot
  grf_vertical_min: -50.0      # N, load-cell drift
  grf_friction_max: 1.0        # |Fx| <= 1.0 Fz + grf_margin: rubber on a treadmill belt
  grf_margin: 50.0             # N
sensors:
  torque_resolution_hip: 0.3   # Section II-A
  torque_resolution_knee: 0.1
control_period: 0.003          # 333 Hz, Section II-A
virtual_mass_single: {backpack: 2.0, thigh: 0.7, shank: 0.5}    # Table IV
virtual_mass_double: {backpack: 3.5, thigh: 1.2, shank: 0.87}   # Table IV
haptic:                                                         # Table V
  hip_stance: {k: 50.0, c: 10.0, q_star_deg: 25.0}
  hip_swing: {k: 30.0, c: 6.0, q_star_deg: 25.0}
  knee_stance: {k: 30.0, c: 6.0, q_star_deg: -45.0}
  knee_swing: {k: 25.0, c: 5.0, q_star_deg: -45.0}
  filter_cutoff_hz: 5.0                                         # Section IV-B
gait:                      # Fig. 2
  f_lim_mode: ratio
  f_lim_ratio: 0.1
  f_lim_absolute: 50.0
  flight_force: 20.0
  debounce: 0.150
  use_horizontal_grf: true
conditioning:              # not in the paper: closed-loop stability of eqs. 15-27
  cutoff_hz: 10.0          # first-order low-pass of the measured estimate residual
  cocontraction_cutoff_hz: 2.0 # WECC, double stance: slower low-pass of the co-contraction pattern
  joint_stop_margin_deg: 0.3 # a leg's residuals zeroed within 0.3 deg of a joint's mechanical stop
