# The emulator's own settings (not MAVLink parameters). Times are simulated time.
physics_rate_hz: 500       # Hz, fixed physics and controller step: runs are repeatable
commander_rate_hz: 100     # Hz, modes, failsafes, land detector and setpoint generation
land_detect_s: 0.3         # s of continuous ground contact before "landed"
home:                      # the local origin (NED 0, 0, 0); PX4 SITL's default home, Zurich
  latitude_deg: 47.397742
  longitude_deg: 8.545594
  altitude_m: 488.0
# Telemetry streams per link, Hz of simulated time (PX4 lockstep: at --speed X they arrive X times
# as often per wall second; HEARTBEAT alone keeps 1 Hz of wall-clock time). SET_MESSAGE_INTERVAL
# changes them per link at run time. The offboard link follows a real PX4's onboard-mode rates.
streams:
  offboard:
    ATTITUDE: 50
    ATTITUDE_QUATERNION: 50
    GLOBAL_POSITION_INT: 50
    LOCAL_POSITION_NED: 30
    ODOMETRY: 30
    POSITION_TARGET_LOCAL_NED: 10
    ATTITUDE_TARGET: 10
    VFR_HUD: 10
    SYS_STATUS: 5
    EXTENDED_SYS_STATE: 5
    GPS_RAW_INT: 5
    SYSTEM_TIME: 1
    TIMESYNC: 10               # PX4 starts its own TIMESYNC exchanges (tc1 = 0, ts1 = its time)
    BATTERY_STATUS: 0.5
    HOME_POSITION: 0.5
  gcs:
    ATTITUDE: 20
    GLOBAL_POSITION_INT: 10
    LOCAL_POSITION_NED: 10
    VFR_HUD: 4
    SYS_STATUS: 1
    EXTENDED_SYS_STATE: 1
    GPS_RAW_INT: 1
    SYSTEM_TIME: 1
    BATTERY_STATUS: 0.5
    HOME_POSITION: 0.5
