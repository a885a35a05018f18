# Paper-like PD position and attitude controller without integrators, in the manner of
# Kumar et al. (IEEE RAM 2010, the controller Yel & Bezzo cite): position PD through a
# position P and velocity P cascade (kp = 8 s^-2, kd = 4 s^-1, damping 0.71), attitude PD through
# an attitude P and rate P cascade (kp = 200 s^-2, kd = 25 s^-1, damping 0.88). Same cascade code as
# `px4`, other gains: a weak rotor leaves a steady attitude error and hence a position offset.
name: pd
description: Kumar-style PD position and attitude control, no integrators
position_p_xy:      {value: 2.0,  unit: 1/s,   source: "design: kp = position_p * velocity_p = 8 s^-2"}
position_p_z:       {value: 2.0,  unit: 1/s,   source: "design, as position_p_xy"}
velocity_p_xy:      {value: 4.0,  unit: 1/s,   source: "design: kd = 4 s^-1, damping 0.71"}
velocity_p_z:       {value: 4.0,  unit: 1/s,   source: "design, as velocity_p_xy"}
velocity_i_xy:      {value: 0.0,  unit: 1/s^2, source: "PD: no integrator"}
velocity_i_z:       {value: 0.0,  unit: 1/s^2, source: "PD: no integrator"}
velocity_d_xy:      {value: 0.0,  unit: "1",   source: "PD: derivative is the velocity term"}
velocity_d_z:       {value: 0.0,  unit: "1",   source: "PD"}
velocity_i_limit_xy: {value: 0.0, unit: m/s^2, source: "PD: no integrator"}
velocity_i_limit_z:  {value: 0.0, unit: m/s^2, source: "PD: no integrator"}
attitude_p_roll:    {value: 8.0,  unit: 1/s,   source: "design: attitude kp = 8 * 25 = 200 s^-2"}
attitude_p_pitch:   {value: 8.0,  unit: 1/s,   source: "design, as attitude_p_roll"}
attitude_p_yaw:     {value: 3.0,  unit: 1/s,   source: "design"}
rate_p_roll:        {value: 25.0, unit: 1/s,   source: "design: attitude kd = 25 s^-1, damping 0.88"}
rate_p_pitch:       {value: 25.0, unit: 1/s,   source: "design, as rate_p_roll"}
rate_p_yaw:         {value: 8.0,  unit: 1/s,   source: "design"}
rate_i_roll:        {value: 0.0,  unit: 1/s^2, source: "PD: no integrator"}
rate_i_pitch:       {value: 0.0,  unit: 1/s^2, source: "PD: no integrator"}
rate_i_yaw:         {value: 0.0,  unit: 1/s^2, source: "PD: no integrator"}
rate_d_roll:        {value: 0.0,  unit: "1",   source: "PD"}
rate_d_pitch:       {value: 0.0,  unit: "1",   source: "PD"}
rate_d_yaw:         {value: 0.0,  unit: "1",   source: "PD"}
rate_i_limit_roll:  {value: 0.0,  unit: rad/s^2, source: "PD: no integrator"}
rate_i_limit_pitch: {value: 0.0,  unit: rad/s^2, source: "PD: no integrator"}
rate_i_limit_yaw:   {value: 0.0,  unit: rad/s^2, source: "PD: no integrator"}
tilt_max:           {value: 0.7854, unit: rad, source: "as px4 (MPC_TILTMAX_AIR 45 deg)"}
rate_max_roll:      {value: 3.84, unit: rad/s, source: "as px4"}
rate_max_pitch:     {value: 3.84, unit: rad/s, source: "as px4"}
rate_max_yaw:       {value: 3.49, unit: rad/s, source: "as px4"}
velocity_max_xy:    {value: 12.0, unit: m/s,   source: "as px4"}
velocity_max_up:    {value: 3.0,  unit: m/s,   source: "as px4"}
velocity_max_down:  {value: 1.5,  unit: m/s,   source: "as px4"}
thrust_min:         {value: 0.05, unit: "1",   source: "as px4"}
thrust_max:         {value: 1.0,  unit: "1",   source: "as px4"}
idle_thrust:        {value: 0.02, unit: "1",   source: "as px4"}
