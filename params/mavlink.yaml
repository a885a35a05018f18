# MAVLink parameters the emulator serves, with PX4's names, types and (mostly) PX4's defaults.
# type: float = MAV_PARAM_TYPE_REAL32, int = MAV_PARAM_TYPE_INT32 (sent bytewise, as PX4 does).
# readonly: a PARAM_SET is answered with the unchanged value (the client sees the refusal).
# The SIM_* parameters break the vehicle at run time; a ground station can set them mid-flight.
MAV_SYS_ID:       {type: int,   default: 1,    min: 1,    max: 254,  unit: "",    readonly: true, description: "MAVLink system id (instance + 1)"}
SYS_AUTOSTART:    {type: int,   default: 4001, min: 0,    max: 99999, unit: "",   readonly: true, description: "Airframe: generic quadrotor X"}
SYS_FAILURE_EN:   {type: int,   default: 0,    min: 0,    max: 1,    unit: "",    description: "Enable MAV_CMD_INJECT_FAILURE (1 = enabled)"}
MIS_TAKEOFF_ALT:  {type: float, default: 2.5,  min: 0.5,  max: 100.0, unit: m,    description: "Takeoff altitude above home"}
RTL_RETURN_ALT:   {type: float, default: 60.0, min: 0.0,  max: 150.0, unit: m,    description: "Return altitude above home (climbs to it if lower)"}
NAV_ACC_RAD:      {type: float, default: 2.0,  min: 0.05, max: 200.0, unit: m,    description: "Acceptance radius of return and takeoff"}
MPC_XY_CRUISE:    {type: float, default: 5.0,  min: 0.5,  max: 20.0, unit: m/s,  description: "Horizontal speed of the return"}
MPC_TKO_SPEED:    {type: float, default: 1.5,  min: 0.3,  max: 5.0,  unit: m/s,  description: "Climb speed of the takeoff"}
MPC_LAND_SPEED:   {type: float, default: 0.7,  min: 0.2,  max: 3.0,  unit: m/s,  description: "Descent speed of the last metres of a landing"}
MPC_LAND_ALT1:    {type: float, default: 10.0, min: 0.0,  max: 122.0, unit: m,   description: "Below this altitude a landing descends at MPC_LAND_SPEED"}
MPC_Z_VEL_MAX_UP: {type: float, default: 3.0,  min: 0.5,  max: 8.0,  unit: m/s,  description: "Climb speed of the return"}
MPC_Z_VEL_MAX_DN: {type: float, default: 1.5,  min: 0.5,  max: 4.0,  unit: m/s,  description: "Descent speed of a landing above MPC_LAND_ALT1"}
MPC_JERK_AUTO:    {type: float, default: 4.0,  min: 1.0,  max: 80.0, unit: m/s^3, description: "Jerk limit of the automatic modes' trajectory (the takeover from Offboard brakes with it)"}
MPC_ACC_HOR:      {type: float, default: 3.0,  min: 2.0,  max: 15.0, unit: m/s^2, description: "Horizontal acceleration limit of the automatic modes"}
MPC_ACC_UP_MAX:   {type: float, default: 4.0,  min: 2.0,  max: 15.0, unit: m/s^2, description: "Upward acceleration limit of the automatic modes"}
MPC_ACC_DOWN_MAX: {type: float, default: 3.0,  min: 2.0,  max: 15.0, unit: m/s^2, description: "Downward acceleration limit of the automatic modes"}
COM_OF_LOSS_T:    {type: float, default: 1.0,  min: 0.0,  max: 60.0, unit: s,    description: "Offboard setpoint timeout: failsafe after this long without a setpoint"}
COM_OBL_RC_ACT:   {type: int,   default: 0,    min: 0,    max: 7,    unit: "",    description: "Offboard-loss action: 0 Position, 1 Altitude, 2 Manual (all three: Return without RC), 3 Return, 4 Land, 5 Hold, 6 Terminate, 7 Disarm"}
COM_DISARM_LAND:  {type: float, default: 2.0,  min: -1.0, max: 20.0, unit: s,    description: "Auto-disarm this long after landing (< 0 disables)"}
COM_DISARM_PRFLT: {type: float, default: 10.0, min: -1.0, max: 60.0, unit: s,    description: "Auto-disarm this long after arming without a takeoff (< 0 disables)"}
COM_RC_IN_MODE:   {type: int,   default: 1,    min: 0,    max: 4,    unit: "",    readonly: true, description: "RC input source (this emulator has no RC)"}
GF_ACTION:        {type: int,   default: 2,    min: 0,    max: 5,    unit: "",    description: "Geofence breach action: 0 none, 1 warning, 2 Hold, 3 Return, 4 Terminate, 5 Land"}
GF_MAX_HOR_DIST:  {type: float, default: 500.0, min: 0.0, max: 10000.0, unit: m, description: "Horizontal fence radius around home (0 disables; PX4's default is 0, this emulator ships a fence so hostile setpoints cannot fly it away)"}
GF_MAX_VER_DIST:  {type: float, default: 120.0, min: 0.0, max: 1000.0, unit: m,  description: "Fence ceiling above home (0 disables)"}
BAT_N_CELLS:      {type: int,   default: 3,    min: 1,    max: 16,   unit: "",    readonly: true, description: "Battery cells (from the vehicle file)"}
BAT_LOW_THR:      {type: float, default: 0.15, min: 0.0,  max: 0.5,  unit: "",    description: "Low battery warning, fraction"}
BAT_CRIT_THR:     {type: float, default: 0.07, min: 0.0,  max: 0.5,  unit: "",    description: "Critical battery: arming is refused below it, fraction"}
SIM_BAT_DRAIN:    {type: float, default: 60.0, min: 1.0,  max: 86400.0, unit: s, description: "Simulated battery: time to drain from full while armed"}
SIM_BAT_MIN_PCT:  {type: float, default: 50.0, min: 0.0,  max: 100.0, unit: "%", description: "Simulated battery stops draining at this charge"}
SIM_THR_EFF1:     {type: float, default: 1.0,  min: 0.0,  max: 1.0,  unit: "",    description: "Fraction of commanded thrust motor 1 (front-right) delivers"}
SIM_THR_EFF2:     {type: float, default: 1.0,  min: 0.0,  max: 1.0,  unit: "",    description: "Fraction of commanded thrust motor 2 (rear-left) delivers"}
SIM_THR_EFF3:     {type: float, default: 1.0,  min: 0.0,  max: 1.0,  unit: "",    description: "Fraction of commanded thrust motor 3 (front-left) delivers"}
SIM_THR_EFF4:     {type: float, default: 1.0,  min: 0.0,  max: 1.0,  unit: "",    description: "Fraction of commanded thrust motor 4 (rear-right) delivers"}
SIM_ROLL_BIAS:    {type: float, default: 0.0,  min: -0.6, max: 0.6,  unit: rad,  description: "Bias added to the commanded roll angle"}
SIM_PITCH_BIAS:   {type: float, default: 0.0,  min: -0.6, max: 0.6,  unit: rad,  description: "Bias added to the commanded pitch angle"}
SIM_WIND_N:       {type: float, default: 0.0,  min: -25.0, max: 25.0, unit: m/s, description: "Mean wind towards north"}
SIM_WIND_E:       {type: float, default: 0.0,  min: -25.0, max: 25.0, unit: m/s, description: "Mean wind towards east"}
SIM_WIND_D:       {type: float, default: 0.0,  min: -10.0, max: 10.0, unit: m/s, description: "Mean wind downwards"}
SIM_WIND_GUST:    {type: float, default: 0.0,  min: 0.0,  max: 10.0, unit: m/s,  description: "RMS gust speed per horizontal axis"}
SIM_EST_PROF:     {type: int,   default: 0,    min: 0,    max: 4,    unit: "",    description: "Estimate profile (params/estimates: 0 ideal, 1 gnss, 2 mocap, 3 vision, 4 px4-sih)"}
SIM_EST_DELAY:    {type: float, default: 0.0,  min: 0.0,  max: 0.5,  unit: s,    description: "Output delay of the published estimate (telemetry time stamps say when it was valid)"}
SIM_EST_BIAS_N:   {type: float, default: 0.0,  min: -10.0, max: 10.0, unit: m,   description: "Bias of the position estimate, north"}
SIM_EST_BIAS_E:   {type: float, default: 0.0,  min: -10.0, max: 10.0, unit: m,   description: "Bias of the position estimate, east"}
SIM_EST_BIAS_D:   {type: float, default: 0.0,  min: -10.0, max: 10.0, unit: m,   description: "Bias of the position estimate, down"}
SENS_BOARD_X_OFF: {type: float, default: 0.0,  min: -30.0, max: 30.0, unit: deg, description: "IMU mount roll offset the estimator is told wrongly (as PX4: the vehicle flies tilted; -8 drifts east)"}
SENS_BOARD_Y_OFF: {type: float, default: 0.0,  min: -30.0, max: 30.0, unit: deg, description: "IMU mount pitch offset, as SENS_BOARD_X_OFF"}
SIM_FLT_RAMP:     {type: float, default: 0.0,  min: 0.0,  max: 600.0, unit: s,   description: "A SIM_* change ramps to its new value over this long (0 = a step)"}
