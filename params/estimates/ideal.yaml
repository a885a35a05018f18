# The true state: the SITL's controller and telemetry see the physics exactly (the default).
name: ideal
description: the true state, no estimation error
period_s:               {value: 0.01, unit: s,   source: "EKF2's filter update period (EKF2_PREDICT_US 10 ms); unused without errors"}
delay_s:                {value: 0.0,  unit: s,   source: "none"}
position_xy_gm_sigma:   {value: 0.0,  unit: m,   source: "none"}
position_xy_gm_tau:     {value: 1.0,  unit: s,   source: "unused"}
position_xy_white:      {value: 0.0,  unit: m,   source: "none"}
position_z_gm_sigma:    {value: 0.0,  unit: m,   source: "none"}
position_z_gm_tau:      {value: 1.0,  unit: s,   source: "unused"}
position_z_white:       {value: 0.0,  unit: m,   source: "none"}
velocity_xy_gm_sigma:   {value: 0.0,  unit: m/s, source: "none"}
velocity_xy_gm_tau:     {value: 1.0,  unit: s,   source: "unused"}
velocity_xy_white:      {value: 0.0,  unit: m/s, source: "none"}
velocity_z_gm_sigma:    {value: 0.0,  unit: m/s, source: "none"}
velocity_z_gm_tau:      {value: 1.0,  unit: s,   source: "unused"}
velocity_z_white:       {value: 0.0,  unit: m/s, source: "none"}
attitude_gm_sigma:      {value: 0.0,  unit: rad, source: "none"}
attitude_gm_tau:        {value: 1.0,  unit: s,   source: "unused"}
attitude_white:         {value: 0.0,  unit: rad, source: "none"}
origin_sigma_xy:        {value: 0.0,  unit: m,   source: "none"}
origin_sigma_z:         {value: 0.0,  unit: m,   source: "none"}
offset_n:               {value: 0.0,  unit: m,   source: "none"}
offset_e:               {value: 0.0,  unit: m,   source: "none"}
offset_d:               {value: 0.0,  unit: m,   source: "none"}
