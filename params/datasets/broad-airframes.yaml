# The broad task distribution over a distribution of vehicles (issue 16, item 4): each task
# also draws its airframe and its controller's gains, so that a vehicle never trained on (PX4's
# own quad, whose constants appear nowhere here) is one more task, adapted in flight like a
# fault. 48 vehicles, task i flies vehicle i % 48 (about 8 tasks, 33 flights each). The faults,
# trajectories and exclusions are broad.yaml's; the samples are the truth (as broad.yaml), so
# that what this adds is the vehicle spread alone. Ranges are [low, high], drawn log-uniformly
# (uniformly where low is 0); companion/learning/airframes.py derives a consistent quad-X.
name: broad-airframes
vehicle: hummingbird            # gives what is not drawn (the battery)
fc: px4                         # gives every gain without a range below
setpoint_rate_hz: 20
seed: 0
trajectories: missions/training/random.yaml
airframes:
  count: 48
  seed: 21
  # Airframe classes from the paper's 0.5 kg Hummingbird to 2-2.5 kg 500-650 mm quads
  # (Holybro X500 V2: 2.0 kg, params/vehicles/x500.yaml).
  mass: [0.4, 2.5]                          # kg
  # arm = c * m^(1/3): Hummingbird 0.17 m at 0.5 kg (c = 0.21), X500 0.246 m at 2.0 kg (0.20);
  # the spread covers compact (c = 0.15) to long-armed (0.27) frames of the same mass.
  arm_length_per_cbrt_mass: [0.15, 0.27]    # m / kg^(1/3)
  # J_xx / (m L^2): 0.25 Hummingbird (RotorPy), 0.18 X500 (Gazebo model); 0.12 for mass
  # concentrated at the hub, 0.5 for heavy motors and props on long arms plus a wide payload.
  inertia_ratio: [0.12, 0.5]
  yaw_inertia_ratio: [1.5, 2.1]             # J_zz / J_xx: 1.93 Hummingbird, 1.85 X500
  # 4 T_max / (m g): 1.74 X500 (Gazebo), 4.1 Hummingbird (20 N datasheet); PX4's hover
  # thrust MPC_THR_HOVER 0.2-0.6 on typical builds is thrust-to-weight 1.7-5.
  thrust_to_weight: [1.6, 4.5]
  rotor_speed_max: [700.0, 1400.0]          # rad/s: 950 Hummingbird, 1000 X500; 10-13 inch props spin slower, 5-inch faster
  moment_to_thrust: [0.010, 0.030]          # m, k_m / k_f: 0.024 Hummingbird, 0.016 X500
  # spin-up time constant: 5 ms Hummingbird (RotorPy), 12.5 ms X500 (Gazebo); tens of ms for
  # 10-15 inch props with their inertia (motor/prop bench tests report 20-80 ms).
  motor_time_constant_up: [0.005, 0.08]     # s
  motor_down_to_up: [1.0, 2.0]              # X500 Gazebo: 25 / 12.5 ms
  rotor_drag_coefficient: [4.0e-5, 2.0e-4]  # kg/rad: 1.19e-4 Hummingbird, 8.1e-5 X500
  induced_inflow_coefficient: [0.0, 3.0e-4] # kg/rad: 2.32e-4 Hummingbird, 0 X500 (Gazebo has none)
  parasitic_drag_xy: [0.003, 0.02]          # N/(m/s)^2: 0.005 Hummingbird, 0.01 X500 (estimate)
  parasitic_drag_z_to_xy: [1.5, 3.0]        # 2 Hummingbird, 3 X500
# The fixed controller's gains, per vehicle: PX4's MPC_*/MC_* defaults (params/fc/px4.yaml)
# inside the ranges users tune them to; each range lies within PX4's documented min/max
# (src/modules/mc_pos_control/multicopter_position_control_gain_params.c,
# mc_att_control_params.c, mc_rate_control/mc_rate_control_params.c).
gains:
  position_p_xy: [0.6, 1.6]      # MPC_XY_P: default 0.95, PX4 range 0-2
  position_p_z: [0.6, 1.5]       # MPC_Z_P: default 1.0, range 0.1-1.5
  velocity_p_xy: [1.2, 4.0]      # MPC_XY_VEL_P_ACC: default 1.8, range 1.2-5
  velocity_i_xy: [0.1, 1.6]      # MPC_XY_VEL_I_ACC: default 0.4, range 0-60
  velocity_d_xy: [0.1, 0.6]      # MPC_XY_VEL_D_ACC: default 0.2, range 0.1-2
  velocity_p_z: [2.5, 8.0]       # MPC_Z_VEL_P_ACC: default 4, range 2-15
  velocity_i_z: [0.5, 3.0]       # MPC_Z_VEL_I_ACC: default 2, range 0.2-3
  attitude_p_roll: [4.0, 10.0]   # MC_ROLL_P: default 6.5, range 0-12
  attitude_p_pitch: [4.0, 10.0]  # MC_PITCH_P: default 6.5, range 0-12
  # The rate loops' P, I and D together (loop shape kept): in acceleration units the gain is
  # MC_ROLLRATE_P times the vehicle's torque authority, which users tune per airframe;
  # 0.5-2 times params/fc/px4.yaml is MC_ROLLRATE_P 0.075-0.3 on an X500 (range 0.01-0.5).
  rate_loop_scale: [0.5, 2.0]
random_tasks:
  count: 400
  seed: 5
  mixture:                       # weights of the fault families
    nominal: 0.05
    thrust_loss: 0.45
    attitude_bias: 0.25
    thrust_and_bias: 0.10
    wind: 0.15
  thrust_loss: {paper_propellers: [1, 2, 3], efficiency: [0.5, 1.0]}
  attitude_bias: {roll_rad: [-0.2, 0.2], pitch_rad: [-0.1, 0.1]}
  wind: {speed_m_s: [0.0, 3.0], gust_m_s: [0.0, 1.0]}
  onset: {probability: 0.3, onset_s: [1.0, 6.0], ramp_probability: 0.5, ramp_s: [0.5, 5.0]}
  exclude:                       # the held-out test faults and a band around them
    - {kind: thrust_loss, paper_propeller: 2, efficiency: 0.7, tolerance: 0.03}
    - {kind: attitude_bias, roll_rad: -0.14, tolerance: 0.02}
    - {kind: attitude_bias, roll_rad: -0.17, tolerance: 0.02}
    - {kind: attitude_bias, roll_rad: -0.05, tolerance: 0.02}
