# The mission check's bounds (`companion mission check`, and `companion fly` before arming).
# Altitudes are above home, with the ground taken flat at home's height (a mission has no
# terrain); speeds and accelerations are the desired path's peaks, per vehicle (params/vehicles/).
# The geofence is the flight controller's: the check reads GF_MAX_HOR_DIST and GF_MAX_VER_DIST
# from params/mavlink.yaml (the SITL's defaults), so keep the path inside them by `fence_margin_m`.
clearance_min_m:  {value: 0.5, unit: m, source: "design: 2.5 rotor diameters of a Hummingbird (0.2 m props) above the ground, where ground effect adds under 0.3 % thrust (Cheeseman & Bennett 1955: T/T_inf = 1 / (1 - (R/4z)^2)); the shipped missions fly at 1 m"}
fence_margin_m:   {value: 1.5, unit: m, source: "params/companion.yaml flight.corridor_m: the vehicle may be that far off the path before the flight is ended, so the path stays that far inside the fence"}
obstacle_margin_m: {value: 0.0, unit: m, source: "design: beyond the vehicle's own half-span (its arm_length plus a rotor radius, below), no extra margin: an obstacle's radius is the author's keep-out"}
vehicles:
  hummingbird:
    half_span_m:              {value: 0.27,  unit: m,     source: "params/vehicles/hummingbird.yaml arm_length 0.17 m plus an 8-inch rotor's radius 0.10 m"}
    speed_horizontal_max_m_s: {value: 5.0,   unit: m/s,   source: "params/companion.yaml limits.speed_max_m_s (the velocity setpoint's clamp; faster paths cannot be commanded), equal to PX4 MPC_XY_CRUISE's default"}
    speed_up_max_m_s:         {value: 3.0,   unit: m/s,   source: "PX4 MPC_Z_VEL_MAX_UP default (params/fc/px4.yaml velocity_max_up)"}
    speed_down_max_m_s:       {value: 1.5,   unit: m/s,   source: "PX4 MPC_Z_VEL_MAX_DN default (params/fc/px4.yaml velocity_max_down)"}
    accel_horizontal_max_m_s2: {value: 3.0,  unit: m/s^2, source: "PX4 MPC_ACC_HOR default (auto modes); the vehicle reaches g tan(MPC_TILTMAX_AIR 45 deg) = 9.8"}
    accel_up_max_m_s2:        {value: 4.0,   unit: m/s^2, source: "PX4 MPC_ACC_UP_MAX default; the vehicle reaches 20 N / 0.5 kg - g = 30"}
    accel_down_max_m_s2:      {value: 3.0,   unit: m/s^2, source: "PX4 MPC_ACC_DOWN_MAX default"}
    distance_max_m:           {value: 300.0, unit: m,     source: "estimate: visual line of sight of a 0.5 m quadrotor (EASA open category flights are VLOS); a pilot loses its attitude beyond a few hundred metres"}
  x500:
    half_span_m:              {value: 0.37,  unit: m,     source: "params/vehicles/x500.yaml arm_length 0.246 m plus a 10-inch rotor's radius 0.127 m"}
    speed_horizontal_max_m_s: {value: 5.0,   unit: m/s,   source: "params/companion.yaml limits.speed_max_m_s, equal to PX4 MPC_XY_CRUISE's default"}
    speed_up_max_m_s:         {value: 3.0,   unit: m/s,   source: "PX4 MPC_Z_VEL_MAX_UP default"}
    speed_down_max_m_s:       {value: 1.5,   unit: m/s,   source: "PX4 MPC_Z_VEL_MAX_DN default"}
    accel_horizontal_max_m_s2: {value: 3.0,  unit: m/s^2, source: "PX4 MPC_ACC_HOR default"}
    accel_up_max_m_s2:        {value: 4.0,   unit: m/s^2, source: "PX4 MPC_ACC_UP_MAX default; the vehicle reaches 34 N / 2 kg - g = 7.3"}
    accel_down_max_m_s2:      {value: 3.0,   unit: m/s^2, source: "PX4 MPC_ACC_DOWN_MAX default"}
    distance_max_m:           {value: 500.0, unit: m,     source: "estimate: visual line of sight of a 0.7 m quadrotor (EASA open category flights are VLOS)"}
