# PX4-like cascade (multicopter position + attitude control of PX4 v1.14), integrators in the
# velocity and rate loops. Gains are in acceleration units (m/s^2 per m/s, rad/s^2 per rad/s) so
# that one profile fits both shipped vehicles: PX4's MC_*RATE_* are the same gains divided by the
# vehicle's torque authority. The flight controller is fixed: nothing on MAVLink changes it.
name: px4
description: PX4-like cascade with velocity and rate integrators
position_p_xy:      {value: 0.95, unit: 1/s,   source: "PX4 MPC_XY_P default"}
position_p_z:       {value: 1.0,  unit: 1/s,   source: "PX4 MPC_Z_P default"}
velocity_p_xy:      {value: 1.8,  unit: 1/s,   source: "PX4 MPC_XY_VEL_P_ACC default"}
velocity_p_z:       {value: 4.0,  unit: 1/s,   source: "PX4 MPC_Z_VEL_P_ACC default"}
velocity_i_xy:      {value: 0.4,  unit: 1/s^2, source: "PX4 MPC_XY_VEL_I_ACC default"}
velocity_i_z:       {value: 2.0,  unit: 1/s^2, source: "PX4 MPC_Z_VEL_I_ACC default"}
velocity_d_xy:      {value: 0.2,  unit: "1",   source: "PX4 MPC_XY_VEL_D_ACC default"}
velocity_d_z:       {value: 0.0,  unit: "1",   source: "PX4 MPC_Z_VEL_D_ACC default"}
velocity_i_limit_xy: {value: 3.0, unit: m/s^2, source: "design: bounds the integral's acceleration (PX4 bounds it through thrust saturation)"}
velocity_i_limit_z:  {value: 4.0, unit: m/s^2, source: "design, as velocity_i_limit_xy"}
attitude_p_roll:    {value: 6.5,  unit: 1/s,   source: "PX4 MC_ROLL_P default"}
attitude_p_pitch:   {value: 6.5,  unit: 1/s,   source: "PX4 MC_PITCH_P default"}
attitude_p_yaw:     {value: 2.8,  unit: 1/s,   source: "PX4 MC_YAW_P default"}
rate_p_roll:        {value: 18.0, unit: 1/s,   source: "PX4 MC_ROLLRATE_P 0.15 times an X500's normalised roll authority (about 120 rad/s^2)"}
rate_p_pitch:       {value: 18.0, unit: 1/s,   source: "as rate_p_roll (MC_PITCHRATE_P 0.15)"}
rate_p_yaw:         {value: 6.0,  unit: 1/s,   source: "PX4 MC_YAWRATE_P 0.2 times an X500's yaw authority (about 30 rad/s^2)"}
rate_i_roll:        {value: 24.0, unit: 1/s^2, source: "PX4 loop shape MC_ROLLRATE_I/P = 0.2/0.15"}
rate_i_pitch:       {value: 24.0, unit: 1/s^2, source: "PX4 loop shape MC_PITCHRATE_I/P = 0.2/0.15"}
rate_i_yaw:         {value: 3.0,  unit: 1/s^2, source: "PX4 loop shape MC_YAWRATE_I/P = 0.1/0.2"}
rate_d_roll:        {value: 0.36, unit: "1",   source: "PX4 loop shape MC_ROLLRATE_D/P = 0.003/0.15 s"}
rate_d_pitch:       {value: 0.36, unit: "1",   source: "PX4 loop shape MC_PITCHRATE_D/P = 0.003/0.15 s"}
rate_d_yaw:         {value: 0.0,  unit: "1",   source: "PX4 MC_YAWRATE_D default"}
rate_i_limit_roll:  {value: 60.0, unit: rad/s^2, source: "design, the role of PX4 MC_RR_INT_LIM 0.3"}
rate_i_limit_pitch: {value: 60.0, unit: rad/s^2, source: "design, the role of PX4 MC_PR_INT_LIM 0.3"}
rate_i_limit_yaw:   {value: 10.0, unit: rad/s^2, source: "design, the role of PX4 MC_YR_INT_LIM 0.3"}
tilt_max:           {value: 0.7854, unit: rad, source: "PX4 MPC_TILTMAX_AIR 45 deg"}
rate_max_roll:      {value: 3.84, unit: rad/s, source: "PX4 MC_ROLLRATE_MAX 220 deg/s"}
rate_max_pitch:     {value: 3.84, unit: rad/s, source: "PX4 MC_PITCHRATE_MAX 220 deg/s"}
rate_max_yaw:       {value: 3.49, unit: rad/s, source: "PX4 MC_YAWRATE_MAX 200 deg/s"}
velocity_max_xy:    {value: 12.0, unit: m/s,   source: "PX4 MPC_XY_VEL_MAX default"}
velocity_max_up:    {value: 3.0,  unit: m/s,   source: "PX4 MPC_Z_VEL_MAX_UP default"}
velocity_max_down:  {value: 1.5,  unit: m/s,   source: "PX4 MPC_Z_VEL_MAX_DN default"}
thrust_min:         {value: 0.05, unit: "1",   source: "PX4 MPC_THR_MIN default (fraction of maximum thrust)"}
thrust_max:         {value: 1.0,  unit: "1",   source: "PX4 MPC_THR_MAX default"}
idle_thrust:        {value: 0.02, unit: "1",   source: "armed on the ground: PX4 spins the motors at idle"}
