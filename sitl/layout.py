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
N_CH = 10
START, TARGET, ONSET, RAMP = 0, 1, 2, 3

# Gust shape G[i, axis, component, :]: a sum of sinusoids, seeded per vehicle.
N_GUST_COMPONENTS = 3
G_OMEGA, G_PHASE, G_WEIGHT = 0, 1, 2

NOMINAL = (1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # the healthy value of each channel
