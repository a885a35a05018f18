# EKF2 on an ordinary GNSS receiver (no RTK): decimetres of position error correlated over
# seconds, and the local origin where the estimator first had a fix (so the ground is not at
# z = 0). For completeness: no correction method can see errors it is not told about.
name: gnss
description: EKF2 on ordinary GNSS (decimetres, correlated; the origin at the first fix)
period_s:               {value: 0.01,  unit: s,   source: "EKF2's filter update period (EKF2_PREDICT_US 10 ms)"}
delay_s:                {value: 0.0,   unit: s,   source: "add latency as profile@delay"}
position_xy_gm_sigma:   {value: 0.25,  unit: m,   source: "PX4 SIH measured (../shared/px4-sih README): the vehicle wanders +-0.5 m laterally with no fault; PX4's simulated receiver has 0.2 m horizontal noise"}
position_xy_gm_tau:     {value: 20.0,  unit: s,   source: "GNSS errors correlated over tens of seconds (satellite geometry, multipath)"}
position_xy_white:      {value: 0.02,  unit: m,   source: "assumed"}
position_z_gm_sigma:    {value: 0.3,   unit: m,   source: "PX4's simulated receiver: 0.5 m vertical noise, filtered by EKF2 with the barometer"}
position_z_gm_tau:      {value: 20.0,  unit: s,   source: "as horizontal"}
position_z_white:       {value: 0.05,  unit: m,   source: "assumed"}
velocity_xy_gm_sigma:   {value: 0.08,  unit: m/s, source: "PX4's simulated receiver: 0.06-0.16 m/s velocity noise (../shared/px4-sih README)"}
velocity_xy_gm_tau:     {value: 2.0,   unit: s,   source: "the filter's velocity time constant"}
velocity_xy_white:      {value: 0.02,  unit: m/s, source: "assumed"}
velocity_z_gm_sigma:    {value: 0.1,   unit: m/s, source: "as horizontal, vertical slightly worse"}
velocity_z_gm_tau:      {value: 2.0,   unit: s,   source: "as horizontal"}
velocity_z_white:       {value: 0.03,  unit: m/s, source: "assumed"}
attitude_gm_sigma:      {value: 0.01,  unit: rad, source: "about 0.6 deg EKF2 tilt error"}
attitude_gm_tau:        {value: 20.0,  unit: s,   source: "IMU bias drift"}
attitude_white:         {value: 0.002, unit: rad, source: "0.1 deg"}
origin_sigma_xy:        {value: 0.3,   unit: m,   source: "the first fix's horizontal error"}
origin_sigma_z:         {value: 0.4,   unit: m,   source: "PX4 SIH measured: at rest local z between about -0.8 and +0.8 m over 80 fresh starts"}
offset_n:               {value: 0.0,   unit: m,   source: "none"}
offset_e:               {value: 0.0,   unit: m,   source: "none"}
offset_d:               {value: 0.0,   unit: m,   source: "none"}
