# The X2's CAN network for `exo-drake x2-bridge` and `exo-drake sim-x2-can`
# (exo_drake.hardware.x2.config.X2Config; unknown keys are an error, every
# field is range-checked at load). Facts from CORC, CANOpenRobotController
# at 1d8dc3c746d86cb284a5a7501d62a32d99d67609 (docs/x2.md has the table with
# file and line). Copy this file for your robot: homing offsets, the gauge
# scale factors of your boards, the channel.
bus:
  interface: socketcan       # udp_multicast between processes on one machine
  channel: can0
  bitrate: 1000000           # set on the interface: ip link set can0 type can bitrate 1000000
  port: 43113                # udp_multicast only
  hop_limit: 0               # udp_multicast: must be 0, nothing leaves the machine
master_node_id: 80           # CORC core/application.h:69 NODEID
drives:
  node_ids: [1, 2, 3, 4]     # LH, LK, RH, RK: X2Robot.cpp:7-12, :611 (joint id + 1)
  hip_pairs: [250880, 0, 90, 0]    # X2Robot.cpp:17-22 hipJDP [drivePosA, drivePosB, jointPosA deg, jointPosB deg]
  knee_pairs: [0, 250880, 0, -90]  # X2Robot.cpp:26-31 kneeJDP
  position_offset_rad: [0.0, 0.0, 0.0, 0.0]  # CORC q0 from homing (Joint.cpp:173-182); set after homing
  motor_rated_torque: 0.319  # Nm, X2Joint.h:17 MOTOR_RATED_TORQUE
  reduction_ratio: 122.5     # X2Joint.h:18 REDUCTION_RATIO
  velocity_per_count_s: 10.0 # X2Joint.cpp:32,36 (drive velocity = 10 x counts/s)
  torque_mode: 4             # Drive.cpp:461 write 0x6060 = 4
  digital_input_pdo: true    # Drive.h:199 TPDO4; CopleyDrive.cpp:10 0x219A
  heartbeat_ms: 20           # not in CORC: 0x1017 written by the bridge
  sync_timeout: true         # not in CORC: 0x1006 = the control period, the drive's SYNC watchdog
gauges:
  node_ids: [17, 18, 19, 20] # X2Robot.cpp:640-643 (id + 17)
  scale: [-0.324, -0.1326, 0.326, -0.137]  # Nm/count, config/x2_params.yaml:12
  initial_offset: 1500.0     # FourierForceSensor.cpp:8 calibrationOffset(1500)
  calibration_time: 2.0      # s, FourierForceSensor.h:15 calib_time = 2.0
  heartbeat_ms: 0            # CORC configures none on the boards
grf:
  node_ids: [33, 34]         # X2Robot.cpp:645-648 (id + 33); 33 = index 0 = left (assumed, joint order left first)
  scale: [1.0, 1.0]          # N/count, config/x2_params.yaml:13
  initial_offset: 1500.0     # the same FourierForceSensor class
  heartbeat_ms: 0
handle:
  node_id: 9                 # X2Robot.cpp:659 FourierHandle(9)
  e_stop_button: 0           # RED, FourierHandle.h:22; X2Robot.cpp:832 safetyCheck
  dead_man_button: 3         # GREEN, FourierHandle.h:25; X2DemoState.cpp:31-32
  heartbeat_ms: 0
imu:
  enabled: true              # false: CORC's fallback without an IMU (X2Robot.cpp:407-409, 433-435): upright, rate 0
  channel: can1              # config/x2_params.yaml:25 (commented out there); empty = on the CANopen bus
  network_id: 141            # config/x2_params.yaml:27
conventions:
  joint_sign: [1, 1, 1, 1]   # CORC's angles are the project's: hip + flexion (hipJDP), knee 0 straight, - flexion (kneeJDP)
  gauge_sign: [1, 1, 1, 1]   # the scale factors' signs already give CORC's joint torque sign, the project's
  backpack_upright_rad: 1.5707963267948966  # CORC's angle upright: pi/2 (X2Robot.cpp:408, :423)
  backpack_sign: 1.0         # theta0 = +(CORC - pi/2): CORC adds it to the hip angles (X2Robot.cpp:425-428, :895-898); see docs/x2.md
  backpack_rate_sign: 1.0    # X2Robot.cpp:457
  grf_sign: [1, 1]           # contact when above the threshold (x2_params.yaml:14): load is positive
safety:
  ramp_in: 0.5               # s, torque blends in after the dead-man is pressed
  ramp_out: 0.2              # s, and out after it is released
  pdo_timeout_periods: 3     # the gate's watchdog (3 periods): missing this long -> zero torque
  heartbeat_timeout_factor: 2.5
  pdo_deadline_fraction: 0.5 # real time: process data awaited until 0.5 period after SYNC
  command_wait_fraction: 0.8 # real time: the command awaited until 0.8 period
