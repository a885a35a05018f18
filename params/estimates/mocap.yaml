# A motion-capture room (Vicon, OptiTrack) fused by EKF2 as external vision, like the paper's
# experiments. The cameras resolve markers to a fraction of a millimetre; what the autopilot
# publishes is the filter's output, a little smoother and a little correlated (calibration,
# marker occlusion), and its velocity is the filter's, not a raw derivative.
name: mocap
description: motion capture fused by EKF2 (sub-millimetre position, mm/s velocity)
period_s:               {value: 0.01,   unit: s,   source: "EKF2's filter update period (EKF2_PREDICT_US 10 ms)"}
delay_s:                {value: 0.0,    unit: s,   source: "add latency as profile@delay (mocap@50ms): the link, not the room"}
position_xy_gm_sigma:   {value: 0.001,  unit: m,   source: "OptiTrack Prime 13 / Vicon Vero specs: 0.2-0.5 mm marker accuracy; 1 mm for calibration drift over a room"}
position_xy_gm_tau:     {value: 2.0,    unit: s,   source: "assumed: slow marker-set changes as the vehicle turns"}
position_xy_white:      {value: 0.0005, unit: m,   source: "marker jitter at 100+ Hz, as the specs above"}
position_z_gm_sigma:    {value: 0.001,  unit: m,   source: "as horizontal"}
position_z_gm_tau:      {value: 2.0,    unit: s,   source: "as horizontal"}
position_z_white:       {value: 0.0005, unit: m,   source: "as horizontal"}
velocity_xy_gm_sigma:   {value: 0.003,  unit: m/s, source: "EKF2 velocity from EV position at 100 Hz: mm-level position over 10 ms steps, filtered"}
velocity_xy_gm_tau:     {value: 0.3,    unit: s,   source: "the filter's velocity time constant (tenths of a second)"}
velocity_xy_white:      {value: 0.003,  unit: m/s, source: "as above"}
velocity_z_gm_sigma:    {value: 0.003,  unit: m/s, source: "as horizontal"}
velocity_z_gm_tau:      {value: 0.3,    unit: s,   source: "as horizontal"}
velocity_z_white:       {value: 0.003,  unit: m/s, source: "as horizontal"}
attitude_gm_sigma:      {value: 0.0017, unit: rad, source: "0.1 deg: marker-body orientation from a rigid body of 4+ markers"}
attitude_gm_tau:        {value: 5.0,    unit: s,   source: "assumed: calibration, not noise"}
attitude_white:         {value: 0.0005, unit: rad, source: "0.03 deg jitter"}
origin_sigma_xy:        {value: 0.0,    unit: m,   source: "the room's frame is fixed"}
origin_sigma_z:         {value: 0.0,    unit: m,   source: "the room's frame is fixed"}
offset_n:               {value: 0.0,    unit: m,   source: "none"}
offset_e:               {value: 0.0,    unit: m,   source: "none"}
offset_d:               {value: 0.0,    unit: m,   source: "none"}
