# EKF2 as it flies on PX4 SIH with ../shared/px4-sih's RTK-grade set: measured, not assumed.
# Every number is from six ULogs of the paper's slalom (2026-12-18; estimate against SIH's ground
# truth while airborne, 27-32 s each; docs/px4.md "EKF2 on PX4 SIH as an estimate profile"):
# the estimate our SITL flies on when it stands in for PX4 SIH. Position and velocity errors
# are several times those of `vision` and faster; they stand for this simulator's estimator,
# not for a real RTK vehicle's (see vision for that). Made by `scripts/px4-estimate-fit`.
# EKF2's errors are smoother than the first-order processes modelled here: about a 0.2 s mean its
# position error varies by 0.6 mm, where a first-order process of this sigma and time constant
# varies by 5.6 mm (velocity: 1.0 against 1.8 cm/s). The profile's step-to-step position noise
# is therefore harsher than PX4 SIH's.
name: px4-sih
description: EKF2 on PX4 SIH, RTK-grade set (measured; 4-5 cm and 9-12 cm/s, correlated over about 1.5 s)
period_s:               {value: 0.01,   unit: s,   source: "EKF2's filter update period (EKF2_PREDICT_US 10 ms)"}
delay_s:                {value: 0.0,    unit: s,   source: "add latency as profile@delay"}
position_xy_gm_sigma:   {value: 0.036,  unit: m,   source: "measured: rms 4.8-5.5 cm over 6 flights from the error at arming (median 5.1), over sqrt(2): the stationary sigma whose difference from arming is that"}
position_xy_gm_tau:     {value: 1.4,    unit: s,   source: "measured: 1/e of the autocorrelation, 1.2-1.5 s (30 s records: a low estimate)"}
position_xy_white:      {value: 0.0006, unit: m,   source: "measured: 0.6 mm about a 0.2 s running mean"}
position_z_gm_sigma:    {value: 0.051,  unit: m,   source: "measured: rms 4.7-10.5 cm from the error at arming (median 7.2), over sqrt(2), as horizontal"}
position_z_gm_tau:      {value: 1.7,    unit: s,   source: "measured: 1.3-1.9 s (5.8 once)"}
position_z_white:       {value: 0.0006, unit: m,   source: "measured: 0.6 mm"}
velocity_xy_gm_sigma:   {value: 0.115,  unit: m/s, source: "measured: rms 10.8-12.2 cm/s"}
velocity_xy_gm_tau:     {value: 1.4,    unit: s,   source: "measured: 1.2-1.6 s"}
velocity_xy_white:      {value: 0.01,   unit: m/s, source: "measured: 0.95-0.98 cm/s"}
velocity_z_gm_sigma:    {value: 0.09,   unit: m/s, source: "measured: rms 8.6-9.3 cm/s"}
velocity_z_gm_tau:      {value: 1.0,    unit: s,   source: "measured: 0.8-1.2 s"}
velocity_z_white:       {value: 0.011,  unit: m/s, source: "measured: 1.05-1.11 cm/s"}
attitude_gm_sigma:      {value: 0.026,  unit: rad, source: "measured: roll 1.0-1.2 deg, pitch 1.4-1.9 deg rms (yaw 2.4-5.8 deg; one sigma for all axes here)"}
attitude_gm_tau:        {value: 2.5,    unit: s,   source: "measured: 1.2-4.2 s"}
attitude_white:         {value: 0.001,  unit: rad, source: "measured: 0.03-0.07 deg about a 0.2 s running mean"}
origin_sigma_xy:        {value: 0.2,    unit: m,   source: "the first fix, drawn at SIH's stock 0.2 m before the RTK-grade set is applied (measured origin errors about 0.3 m)"}
origin_sigma_z:         {value: 0.5,    unit: m,   source: "as horizontal, SIH's stock 0.5 m vertical"}
offset_n:               {value: 0.0,    unit: m,   source: "none"}
offset_e:               {value: 0.0,    unit: m,   source: "none"}
offset_d:               {value: 0.0,    unit: m,   source: "none"}
