# stepclimb_ros parameters: one file for every node (ros2 run ... --ros-args --params-file).
#
# The vehicle description under `/**` is the paper's prototype (Chugo et al., Table 1 and
# Eqs. 7-12). Frame {4}: origin at wheel 4's axle centre, x forward, y up, z to the right
# (the paper's Fig. 4(b)); metres, radians, kilograms. Positions are at the rest configuration.
# Where the paper does not give a value, the comment says ASSUMPTION and why this value.
/**:
  ros__parameters:
    vehicle:
      wheel_radius: 0.066            # Table 1: wheel diameter 132 mm
      wheel_width: 0.040             # ASSUMPTION: not given; a narrow omni wheel with 12 rollers
      wheel_mass: 0.50               # ASSUMPTION: rotating part of one wheel (included in the masses below)
      reference_wheel: wheel_4       # Sec. 2.3: V0 is set on frame {4}
      body_mass: 9.8                 # ASSUMPTION: Table 1 gives "Back 13.8 kg" for body + rear link; split 9.8 / 4.0
      links: [front, rear]
      wheels: [wheel_1, wheel_2, wheel_3, wheel_4, wheel_5, wheel_6, wheel_7]
      joints: [front_pitch, front_roll, rear_pitch, rear_roll]
      chassis:
        length: 0.40                 # ASSUMPTION: body box 400 mm long (Table 1 "Back 400 mm" read as the rear link; see rear.length)
        width: 0.30                  # ASSUMPTION
        height: 0.10                 # ASSUMPTION
        clearance: 0.114             # ASSUMPTION: underside 0.180 m above ground, the paper's mechanical step limit (Sec. 3.3)
        front_offset: 0.10           # ASSUMPTION: chassis front face 0.10 m ahead of wheel 4, behind the front wheels
      front:
        parent: rear                 # hangs from the back: theta1/gamma1 are relative to it (potentiometers)
        pitch_joint: front_pitch     # theta1
        roll_joint: front_roll       # gamma1
        joint_position: [0.060, 0.0, 0.0]   # front row 0.255 m ahead of the middle row (Table 1) minus the 0.195 m link
        roll_axis_height: 0.0        # ASSUMPTION: the paper's b is not given; 0 puts the roll axis through the joint point
        mass: 7.8                    # Table 1: front 7.8 kg
        length: 0.195                # Table 1: front linkage 195 mm
      rear:
        parent: ground               # the back: theta2/gamma2 are its attitude in ground-aligned frame {4} (tilt sensors); it carries the body wheels
        pitch_joint: rear_pitch      # theta2
        roll_joint: rear_roll        # gamma2
        joint_position: [0.0, 0.0, 0.0]     # ASSUMPTION: the back tilts about the middle axle; theta2/gamma2 are its attitude (tilt sensors, Sec. 2.2)
        roll_axis_height: 0.0        # ASSUMPTION: as front
        mass: 4.0                    # ASSUMPTION: see body_mass (the simulator joins it to the body: the back is one rigid part)
        length: 0.215                # Table 1: middle-rear spacing 215 mm (the "Back 400 mm" is the back's overall length, chassis.length)
      front_pitch:
        sensor: potentiometer        # Sec. 2.2: potentiometers on the passive joint
        limits: [-1.0, 1.0]          # ASSUMPTION: a 0.152 m step needs asin(0.152/0.195) = 0.89 rad
      front_roll:
        sensor: potentiometer
        limits: [-0.35, 0.35]        # ASSUMPTION
      rear_pitch:
        sensor: tilt                 # Sec. 2.2: tilt sensor on the back
        limits: [-1.1, 1.1]          # ASSUMPTION: the back tilts asin(0.180/0.215) = 0.99 rad on the 0.180 m mechanical-limit step
      rear_roll:
        sensor: tilt
        limits: [-0.35, 0.35]        # ASSUMPTION
      # Wheels in the paper's numbering (Fig. 1(a)). ASSUMPTION (the paper shows but does not
      # dimension the omnidirectional arrangement): the link wheels 1, 3, 5, 7 and the reference
      # wheel 4 drive forward; body wheels 2 and 6 drive sideways (their rollers let them roll
      # forward freely), which makes the vehicle holonomic. Link wheels sit 0.15 m either side of
      # the centre line (the paper's R2), body side wheels 0.17 m.
      wheel_1:
        link: rear
        position: [-0.215, 0.0, -0.15]
        drive_direction: [1.0, 0.0, 0.0]
        group: rear
      wheel_2:
        link: body
        position: [0.0, 0.0, -0.17]
        drive_direction: [0.0, 0.0, -1.0]   # pushes left (REP-103 +y)
        group: middle
      wheel_3:
        link: rear
        position: [-0.215, 0.0, 0.15]
        drive_direction: [1.0, 0.0, 0.0]
        group: rear
      wheel_4:
        link: body
        position: [0.0, 0.0, 0.0]
        drive_direction: [1.0, 0.0, 0.0]
        group: middle
      wheel_5:
        link: front
        position: [0.255, 0.0, -0.15]
        drive_direction: [1.0, 0.0, 0.0]
        group: front
      wheel_6:
        link: body
        position: [0.0, 0.0, 0.17]
        drive_direction: [0.0, 0.0, -1.0]   # pushes left (REP-103 +y)
        group: middle
      wheel_7:
        link: front
        position: [0.255, 0.0, 0.15]
        drive_direction: [1.0, 0.0, 0.0]
        group: front
    # The simulated world (stepclimb-bringup --sim, stepclimb-experiment). Nodes ignore it.
    simulation:
      timestep: 0.001                # s, physics step
      floor_friction: 1.1            # static, wheel-floor: about the middle row's traction limit; 15-17 of 20 perturbed draws climb 0.065 m (doc/results.md)
      step_friction: 1.1             # static, wheel-step (real steps are often another material)
      dynamic_friction_ratio: 0.8333 # Table 1: dynamic 0.25 / static 0.3
      slip_speed: 0.005              # m/s of contact sliding above which the dynamic coefficient applies
      chassis_friction: 0.3          # chassis on a step edge
      contact_time_constant: 0.004   # s, wheel contact softness (MuJoCo solref; larger is softer). ASSUMPTION
      contact_damping_ratio: 1.0     # wheel contact damping ratio (1: no bounce)
      motor_inertia: 0.002           # kg m^2 reflected to the wheel. ASSUMPTION: 2e-6 kg m^2 rotor through a 1:32 gear
      wheel_damping: 0.01            # N m s, drive and gear losses. ASSUMPTION
      drive_torque_limit: 8.0        # N m: the most an emulated motor driver applies (the wheel driver's PID limit is wheel_driver_node's gains.<wheel>.torque_limit)
      step_heights: [0.065]          # m, one entry per step (a staircase: several)
      step_distances: [0.3]          # m, front wheels' ground contact at the start to the first edge, then edge to edge
      potentiometer_noise: 0.001     # rad, standard deviation: the board's ADC. ASSUMPTION
      potentiometer_span: 5.760      # rad: 330 deg, the Bourns 3382 rotary position sensor's electrical travel (data sheet)
      potentiometer_resolution: 0.001406  # rad: a 12-bit ADC over the span
      potentiometer_linearity: 0.02  # of the span: +-2 %, Bourns 3382 (data sheet); each track's curve drawn per run
      tilt_noise: 0.002              # rad. ASSUMPTION
      tilt_resolution: 0.001         # rad
      tilt_bandwidth: 18.0           # Hz: a Murata SCA100T inclinometer (gravity plus the back's acceleration, -3 dB at 18 Hz); 0: the true attitude
      sensor_rate: 100.0             # Hz, the sensor board
      sensor_latency: 0.002          # s, reading to delivery (ADC, board loop, CAN frames). ASSUMPTION
      sensor_phase: 0.0              # s a reading precedes the controllers' ticks; 0: taken at a tick, read a period late
      imu_rate: 100.0                # Hz of the back's IMU (MuJoCo's gyro and accelerometer); 0: none (the paper's vehicle)
      gyro_noise_density: 2.44e-4    # rad/s/sqrt(Hz): 0.014 deg/s/sqrt(Hz), Bosch BMG160 (CISS manual 4.11)
      gyro_offset: 0.01745           # rad/s: zero-rate offset 1 deg/s (BMG160), each axis drawn within +- this
      accelerometer_noise_density: 1.18e-3  # m/s^2/sqrt(Hz): 120 ug/sqrt(Hz), Bosch BMA280
      imu_latency: 0.005             # s, measurement to delivery: a 32 Hz filter's group delay (BMG160 at 100 Hz). ASSUMPTION
      imu_phase: 0.0                 # s a measurement precedes the controllers' ticks (as sensor_phase)
      imu_on_board_clock: false      # true: the board reads the IMU in its loop, at its readings (sensor_phase sets both)
      seed: 0



# Every node's settings with their defaults (from the schemas in stepclimb_ros/core; a test keeps
# this file and the schemas equal, so `ros2 param dump` shows these values). Read-only ones are
# fixed for a node's life; the others can be set at run time (`ros2 param set`).
reference_node:
  ros__parameters:
    # the reference controller (core/reference_control.py)
    mode: configuration                  # configuration | fixed
    body_velocity: front_path            # eq13 | row_median | odometry | front_path
    cmd_vel_stamped: false               # read-only
    control_rate: 100.0                  # Hz; 1 .. 500; read-only
    cmd_vel_timeout: 0.5                 # s; 0.01 .. 10
    joint_state_timeout: 0.1             # s; 0.005 .. 10
    joint_state_policy: stop             # stop | fixed
    command_deadband: 0.001              # m/s or rad/s; 0 .. 0.1
    max_joint_rate: 10.0                 # rad/s; 0.1 .. 100
    max_linear_velocity: 0.5             # m/s; 0.01 .. 5
    max_angular_velocity: 1.0            # rad/s; 0.01 .. 10
    max_linear_acceleration: 1.0         # m/s^2; 0.01 .. 50
    max_angular_acceleration: 2.0        # rad/s^2; 0.01 .. 100
    joint_state_source: joint_state_node # the node whose joint_states are used
    accept_foreign_joint_states: false   # true: use other publishers of joint_states too
    odometry_source: joint_state_node    # the node whose odom is used (body_velocity: odometry or front_path)
    accept_foreign_odometry: false       # true: use other publishers of odom too
    # body_velocity front_path (core/front_path.py)
    front_path_tolerance: 0.03           # m; 0 .. 0.5
    front_path_min_rise: 0.015           # m; 0.001 .. 0.5
joint_state_node:
  ros__parameters:
    # joint-state estimation (core/joint_estimation.py)
    source: can                          # can | sim; read-only
    publish_rate: 100.0                  # Hz; 1 .. 1000; read-only
    publish_on: timer                    # timer | arrival (each reading in, at its latency alone); read-only
    sensor_timeout: 0.1                  # s; 0.005 .. 5
    rate_filter_bandwidth: 10.0          # Hz; 0.1 .. 100
    rate_filter_gate: 0.0                # rad; 0 .. 1
    link_rates_from_imu: false           # true: the front link's rates in the ground frame, the gyro's share out (with an imu)
    # the back's IMU on `imu`, where there is one (core/attitude.py)
    imu_timeout: 0.05                    # s; 0.005 .. 5
    attitude_gain: 0.5                   # 0.01 .. 10
    acceleration_rejection: 10.0         # deg; 1 .. 90
    rejection_timeout: 1.0               # s; 0.01 .. 10
    gyro_bias_period: 3.0                # s; 0.1 .. 60
    # odom from wheel_states (core/odometry.py)
    wheel_state_timeout: 0.1             # s; 0.005 .. 5
    # odom's velocity fused with the back's IMU (core/velocity_fusion.py)
    velocity_fusion: false               # true: the IMU's accelerometer and gyro fused with the encoders' odometry
    fusion_accelerometer_noise: 0.02     # m/s^2/sqrt(Hz); 0.0001 .. 1
    fusion_gyro_noise: 0.002             # rad/s/sqrt(Hz); 1e-05 .. 0.1
    fusion_odometry_noise: 0.03          # m/s; 0.001 .. 1
    fusion_gate: 2.0                     # 0.1 .. 100
    fusion_outlier_inflation: 10.0       # 1 .. 10000
    fusion_outlier_time: 0.3             # s; 0.01 .. 10
    # who may publish imu and wheel_states
    imu_source: ""                       # the node whose imu is used; "": none (the bringup's --sim names its simulator)
    accept_foreign_imu: false            # true: use other publishers of imu too
    wheel_state_source: wheel_driver_node # the node whose wheel_states odom is computed from
    accept_foreign_wheel_states: false   # true: use other publishers of wheel_states too
    # the CAN link, with source can (core/can_protocol.py)
    can_interface: socketcan             # read-only
    can_channel: can0                    # read-only
    can_bitrate: 0                       # bit/s; 0 .. 8000000; read-only
    dbc_file: ""                         # read-only
    # calibration per joint: angle = sign * gain * (raw - offset)
    calibration:
      front_pitch:
        offset: 0.0                      # rad; -3.14159 .. 3.14159
        gain: 1.0                        # 0.01 .. 100
        sign: 1                          # -1 .. 1
      front_roll:
        offset: 0.0                      # rad; -3.14159 .. 3.14159
        gain: 1.0                        # 0.01 .. 100
        sign: 1                          # -1 .. 1
      rear_pitch:
        offset: 0.0                      # rad; -3.14159 .. 3.14159
        gain: 1.0                        # 0.01 .. 100
        sign: 1                          # -1 .. 1
      rear_roll:
        offset: 0.0                      # rad; -3.14159 .. 3.14159
        gain: 1.0                        # 0.01 .. 100
        sign: 1                          # -1 .. 1
wheel_driver_node:
  ros__parameters:
    # the CAN link and the drives' frame ids (core/can_protocol.py)
    can_interface: socketcan             # read-only
    can_channel: can0                    # read-only
    can_bitrate: 0                       # bit/s; 0 .. 8000000; read-only
    dbc_file: ""                         # read-only
    command_ids: [257, 258, 259, 260, 261, 262, 263] # 0x101 .. 0x107; read-only
    feedback_ids: [385, 386, 387, 388, 389, 390, 391] # 0x181 .. 0x187; read-only
    # the wheel-driver core (core/wheel_control.py)
    control_rate: 200.0                  # Hz; 1 .. 500; read-only
    reference_timeout: 0.25              # s; 0.01 .. 5
    feedback_timeout: 0.05               # s; 0.005 .. 1
    stop_deceleration: 20.0              # rad/s^2; 0.1 .. 1000
    fault_stops_all: true
    max_wheel_speed: 25.0                # rad/s; 1 .. 200
    max_torque_spread: 0.0               # N m; 0 .. 30
    reference_source: reference_node     # the node whose wheel_reference is obeyed
    accept_foreign_references: false     # true: obey other publishers of wheel_reference too
    # PID gains per wheel (core/pid.py); torque_limit is the PID's output limit
    gains:
      wheel_1:
        kp: 0.4                          # N m per rad/s; 0 .. 50
        ki: 4.0                          # N m per rad; 0 .. 500
        kd: 0.0                          # N m per rad/s^2; 0 .. 5
        kff: 0.01                        # N m per rad/s; 0 .. 5
        torque_limit: 8.0                # N m; 0.01 .. 30
      wheel_2:
        kp: 0.4                          # N m per rad/s; 0 .. 50
        ki: 4.0                          # N m per rad; 0 .. 500
        kd: 0.0                          # N m per rad/s^2; 0 .. 5
        kff: 0.01                        # N m per rad/s; 0 .. 5
        torque_limit: 8.0                # N m; 0.01 .. 30
      wheel_3:
        kp: 0.4                          # N m per rad/s; 0 .. 50
        ki: 4.0                          # N m per rad; 0 .. 500
        kd: 0.0                          # N m per rad/s^2; 0 .. 5
        kff: 0.01                        # N m per rad/s; 0 .. 5
        torque_limit: 8.0                # N m; 0.01 .. 30
      wheel_4:
        kp: 0.4                          # N m per rad/s; 0 .. 50
        ki: 4.0                          # N m per rad; 0 .. 500
        kd: 0.0                          # N m per rad/s^2; 0 .. 5
        kff: 0.01                        # N m per rad/s; 0 .. 5
        torque_limit: 8.0                # N m; 0.01 .. 30
      wheel_5:
        kp: 0.4                          # N m per rad/s; 0 .. 50
        ki: 4.0                          # N m per rad; 0 .. 500
        kd: 0.0                          # N m per rad/s^2; 0 .. 5
        kff: 0.01                        # N m per rad/s; 0 .. 5
        torque_limit: 8.0                # N m; 0.01 .. 30
      wheel_6:
        kp: 0.4                          # N m per rad/s; 0 .. 50
        ki: 4.0                          # N m per rad; 0 .. 500
        kd: 0.0                          # N m per rad/s^2; 0 .. 5
        kff: 0.01                        # N m per rad/s; 0 .. 5
        torque_limit: 8.0                # N m; 0.01 .. 30
      wheel_7:
        kp: 0.4                          # N m per rad/s; 0 .. 50
        ki: 4.0                          # N m per rad; 0 .. 500
        kd: 0.0                          # N m per rad/s^2; 0 .. 5
        kff: 0.01                        # N m per rad/s; 0 .. 5
        torque_limit: 8.0                # N m; 0.01 .. 30
