# A 12 m/s cruise speed: within PX4's MPC_XY_VEL_MAX, over the companion's 5 m/s setpoint clamp.
name: too-fast-cruise
start: [0, 0, -2]
segments:
  - {to: [60, 0, -2], speed_m_s: 12.0}
