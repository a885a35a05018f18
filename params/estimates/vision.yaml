# Visual-inertial odometry or RTK-grade GNSS fused by EKF2: about a centimetre of position and a
# few cm/s of velocity error, mostly correlated (drift, multipath), with little white noise
# (the filter smooths the measurements).
name: vision
description: VIO or RTK GNSS fused by EKF2 (about 1 cm and 3 cm/s, correlated)
period_s:               {value: 0.01,   unit: s,   source: "EKF2's filter update period (EKF2_PREDICT_US 10 ms)"}
delay_s:                {value: 0.0,    unit: s,   source: "add latency as profile@delay (vision@50ms)"}
position_xy_gm_sigma:   {value: 0.01,   unit: m,   source: "u-blox ZED-F9P datasheet: RTK 0.01 m + 1 ppm CEP; VIO (ModalAI VOXL, RealSense T265) drift of about 1% of distance over a 10 m mission"}
position_xy_gm_tau:     {value: 5.0,    unit: s,   source: "multipath and VIO drift vary over seconds"}
position_xy_white:      {value: 0.002,  unit: m,   source: "assumed: the part EKF2 does not smooth"}
position_z_gm_sigma:    {value: 0.015,  unit: m,   source: "ZED-F9P: RTK 0.01 m + 1 ppm R50 vertical, worse than horizontal (geometry)"}
position_z_gm_tau:      {value: 5.0,    unit: s,   source: "as horizontal"}
position_z_white:       {value: 0.003,  unit: m,   source: "as horizontal"}
velocity_xy_gm_sigma:   {value: 0.03,   unit: m/s, source: "ZED-F9P datasheet: velocity accuracy 0.05 m/s; EKF2_GPS_V_NOISE 0.05 (README of ../shared/px4-sih, RTK set)"}
velocity_xy_gm_tau:     {value: 1.0,    unit: s,   source: "the filter's velocity time constant with GNSS velocity fusion"}
velocity_xy_white:      {value: 0.01,   unit: m/s, source: "assumed"}
velocity_z_gm_sigma:    {value: 0.03,   unit: m/s, source: "as horizontal"}
velocity_z_gm_tau:      {value: 1.0,    unit: s,   source: "as horizontal"}
velocity_z_white:       {value: 0.01,   unit: m/s, source: "as horizontal"}
attitude_gm_sigma:      {value: 0.0087, unit: rad, source: "0.5 deg: EKF2 tilt error with a consumer IMU (accelerometer bias of about 0.1 m/s^2)"}
attitude_gm_tau:        {value: 10.0,   unit: s,   source: "accelerometer and gyro bias drift"}
attitude_white:         {value: 0.0017, unit: rad, source: "0.1 deg"}
origin_sigma_xy:        {value: 0.0,    unit: m,   source: "VIO starts at zero; with RTK, PX4's origin is the first fix (use gnss for that)"}
origin_sigma_z:         {value: 0.0,    unit: m,   source: "as horizontal"}
offset_n:               {value: 0.0,    unit: m,   source: "none"}
offset_e:               {value: 0.0,    unit: m,   source: "none"}
offset_d:               {value: 0.0,    unit: m,   source: "none"}
