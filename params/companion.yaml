# The companion's Tracker: rates, the method's gains and limits (SI units: m, s, m/s).
# Gains tuned by `companion tune` (on training missions and faults only) live in
# params/tuned-gains.yaml and take precedence over the `gains` below for the FC profile they
# were tuned for; these defaults fly where no tuned gains exist.
rate_hz: 20                  # setpoint rate; the method's step k is one period (the paper's 20 Hz)
support_k: 20                # K: samples collected before the first adaptation (the paper's K = 20)
history_window: 2000         # samples kept for relearning (k-means prunes them to K)
closest_window_m: 1.0        # m of arc: the closest point is searched from the vehicle's progress
                             # along the path to the clock's, +-this, so that a path crossing itself
                             # is not matched to its other pass (m, not s: a hold has no length)
flight:                      # `companion fly`'s limits
  corridor_m: 1.0            # m off the path (or the transfer leg): the flight ends in Hold (1.5 while the closest point stuck after holds, issue 14)
limits:
  correction_max_m: 1.0            # |c|: the reference never moves further from the path
  correction_speed_max_m_s: 1.0    # |c(k+1) - c(k)| / dt: no step in the reference
  integral_max_m: 0.3              # |ki * sum d|: the integral's share of c
  speed_max_m_s: 5.0               # |r_v|: the velocity setpoint sent to the FC
  prediction_jump_max_m: 0.5       # |p~(k+1) - p(k) - v(k) dt| above this is absurd: fall back
methods:
  none:                        # the FC follows the desired trajectory, nothing corrected
    law: none
  no_predictor:                # the paper's PID rule on the observed deviation d(k), no network
    law: observed
    gains: {kp: 1.0, ki: 0.1, kd: 0.5}
    axes: xyz                  # the honest baseline corrects what best corrects
  paper:                       # the method as published (section IV-C)
    law: paper
    gains: {kp: 1.0, ki: 0.1, kd: 0.5}
    velocity: difference       # r_v(k+1) = (r(k+1) - r(k)) / dt
    monitor: {delta_m: 0.02, relearn: true}   # the paper's delta = 0.02 m
  best:                        # an integrator on the error the adapted model forecasts over a
    law: lookahead             # horizon, with the correction held; before K samples exist the
    gains: {kp: 1.0, ki: 0.1, kd: 0.5}   # non-learned rule flies (kp, kd used only then; ki always)
    velocity: feedforward      # r_v(k+1) = v_d(k+1) + (c(k+1) - c(k)) / dt
    monitor: {delta_m: 0.02, relearn: true, level: measured, sigmas: 3.0, consecutive: 3,
              delta_max_m: 0.1, window_steps: 200}   # judged against this flight's miss level
    latency: compensate        # forecasts start when the state was valid (its telemetry time)
    velocity_filter_s: 0.5     # the velocity made consistent with the positions over 0.5 s
    axes: xyz                  # z corrected on every scenario (the paper's roll-bias runs: x-y)
    lookahead:
      horizon: 8               # steps (0.4 s at 20 Hz): the PD profile has answered a change by then
      step_gain: 0.4           # share of the forecast error corrected per step
      before_k: adapt          # before K: the look-ahead through the meta-model adapted on the samples so far
      bias: measured           # the forecast corrected by the model's own bias, measured by
                               # replaying the last horizon (docs/tracker.md)
    profiles:                  # the cascade answers slower (0.8 s), and on it the non-learned rule
      px4: {lookahead: {horizon: 16, step_gain: 0.4, before_k: rule, bias: none, error: path,
                        vertical_rate_max_m_s: 0.3}}   # did better before K;
                               # the measured bias lost on the tuning set here; the error from the
                               # path, not the clock: a slow cascade may trail it; the vertical
                               # rate bounded: a faster vertical loop than the model's (PX4's
                               # MPC_Z_VEL_P_ACC above 4) limit-cycled otherwise (docs/tracker.md)
