# 10 m up in 2 s: over PX4's MPC_Z_VEL_MAX_UP 3 m/s and MPC_ACC_UP_MAX.
name: climb-too-fast
start: [0, 0, -2]
segments:
  - {to: [0, 0.5, -12], duration_s: 2.0}
