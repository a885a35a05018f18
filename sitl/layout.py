"""Column layout of the engine's arrays; numba folds these module constants at compile time."""

# Vehicle state X[i, :], NED world frame, FRD body frame, SI units.
PX, PY, PZ = 0, 1, 2  # position, m
VX, VY, VZ = 3, 4, 5  # velocity, m/s
QW, QX, QY, QZ = 6, 7, 8, 9  # attitude quaternion body -> NED, Hamilton, scalar first
WX, WY, WZ = 10, 11, 12  # body rates, rad/s
ROTOR = 13  # 13..16 rotor speeds, rad/s, PX4 motor order
N_STATE = 17

# Controller memory and outputs M[i, :].
VEL_INT = 0  # 0..2 velocity integrator, m/s^2 (already multiplied by the I gain)
RATE_INT = 3  # 3..5 rate integrator, rad/s^2 (already multiplied by the I gain)
PREV_VEL = 6  # 6..8 velocity at the previous step, m/s (derivative term)
PREV_RATE = 9  # 9..11 body rates at the previous step, rad/s
YAW_HOLD = 12  # yaw the controller holds when no yaw setpoint is given, rad
CONTACT_T = 13  # time in continuous ground contact, s
ACC = 14  # 14..16 kinematic acceleration of the last step, NED, m/s^2
MOTOR_CMD = 17  # 17..20 mixer output, fraction of maximum thrust per rotor
THRUST_SP = 21  # collective thrust setpoint, fraction of 4 x maximum rotor thrust
Q_SP = 22  # 22..25 attitude setpoint quaternion (after any attitude fault)
N_MEM = 26

# Setpoint S[i, :] as the flight controller receives it; NaN = not given (per axis, as in PX4).
POS_SP = 0  # 0..2 position, m
VEL_SP = 3  # 3..5 velocity feed-forward (with a position) or setpoint (without), m/s
ACC_SP = 6  # 6..8 acceleration feed-forward, m/s^2
YAW_SP = 9  # rad
YAWRATE_SP = 10  # rad/s
ARMED = 11  # 1 armed, 0 disarmed (motors stopped)
IDLE = 12  # 1 = spin at idle on the ground, controller reset (PX4 while landed)
N_SP = 13

# Fault table F[i, channel, :]: a value ramping from START to TARGET over RAMP seconds from ONSET.
CH_THRUST = 0  # 0..3 fraction of commanded thrust rotor i delivers (1 = healthy)
CH_ROLL_BIAS = 4  # rad, added to the commanded roll angle
CH_PITCH_BIAS = 5  # rad, added to the commanded pitch angle
CH_WIND = 6  # 6..8 mean wind, NED, m/s
CH_GUST = 9  # gust amplitude, m/s
CH_EST_BIAS = 10  # 10..12 sensor side: a bias of the position estimate, NED, m
CH_BOARD_ROLL = 13  # sensor side: IMU mount rotation the estimator does not know (SENS_BOARD_X_OFF), rad
CH_BOARD_PITCH = 14  # as CH_BOARD_ROLL about the pitch axis (SENS_BOARD_Y_OFF), rad
N_CH = 15
START, TARGET, ONSET, RAMP = 0, 1, 2, 3

# Gust shape G[i, axis, component, :]: a sum of sinusoids, seeded per vehicle.
N_GUST_COMPONENTS = 3
G_OMEGA, G_PHASE, G_WEIGHT = 0, 1, 2

NOMINAL = (1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,  # the healthy value of each channel
           0.0, 0.0, 0.0, 0.0, 0.0)
SENSOR_CHANNELS = (CH_EST_BIAS, CH_EST_BIAS + 1, CH_EST_BIAS + 2, CH_BOARD_ROLL, CH_BOARD_PITCH)

# Estimator-output model: parameters EP[i, :] per vehicle. Axis groups: position horizontal,
# position vertical, velocity horizontal, velocity vertical, attitude (the order of GROUPS).
N_GROUPS = 5
EP_ON = 0  # 1 = the error processes run (0: the estimate is the truth plus the sensor faults)
EP_GM_SIGMA = 1  # 1..5 stationary sigma of the correlated part per group (m, m, m/s, m/s, rad)
EP_GM_TAU = 6  # 6..10 correlation time of the first-order Gauss-Markov part per group, s
EP_WHITE = 11  # 11..15 sigma of the white part per group, held over one estimator period
EP_ORIGIN = 16  # 16..18 where the local origin lies from the true one (the first fix), NED, m
EP_OFFSET = 19  # 19..21 constant position offset of the estimate, NED, m
EP_PERIOD = 22  # estimator output period, s (EKF2: 10 ms)
EP_DELAY = 23  # the published estimate lags the one the controller flies on by this many physics steps
EP_SEED = 24  # the vehicle's noise stream (an integer below 2^52)
# 25..29 each group's Gauss-Markov factor over one period, exp(-period / tau), and 30..34 its
# drive, sigma sqrt(1 - factor^2); factor -1: no correlated part. Derived from the columns above
# once, when the row is made (an exp and a square root per group and update cost the batch more
# than the estimate itself)
EP_PHI = 25
EP_DRIVE = 30
N_EP = 35

# Estimator state E[i, :]: the error processes.
E_GM = 0  # 0..8 correlated part: position (3), velocity (3), attitude roll/pitch/yaw (3)
E_WHITE = 9  # 9..17 white part, held over the estimator period
E_NEXT = 18  # simulated time of the next estimator update, s
E_COUNT = 19  # updates drawn so far (the counter of the vehicle's noise stream)
# the attitude error's quaternion, cached with the angles it was made from: they change at the
# estimator's rate, not the physics'; NaN angles (a fresh row) match nothing
E_ATT_IN = 20  # 20..22 roll, pitch, yaw error the cached quaternion is of, rad
E_ATT_Q = 23  # 23..26 that quaternion (w, x, y, z)
N_E = 27


# Published-estimate ring R[i, slot, :], one slot per physics step (only with a delay).
R_T, R_P, R_V, R_Q = 0, 1, 4, 7  # validity time s; position m; velocity m/s; quaternion
N_R = 11
