# The broad task distribution recorded as a vehicle records it (issue 12): each flight through
# an estimate profile drawn from the list (the truth, a motion-capture room, VIO/RTK-grade
# estimates twice as often), so that the model meets noisy, correlated estimate errors in
# training. Delays are not drawn: the samples pair each estimate with the time it was valid, as
# the Tracker's latency compensation does in flight. Otherwise as broad.yaml.
#
# Measured (issue 12 session): a broad-state model trained on it for PD (closed form, the
# shipped recipe) flew worse than the shipped one trained on the truth, on the truth and on
# estimates alike (F1* / F2* / bias-0.14, PD, one run: ideal 0.95 / 1.31 / 1.33 cm against
# 0.39 / 0.58 / 0.75; vision 2.31 / 2.85 / 2.42 against 2.25 / 2.56 / 2.23), so it is not
# shipped: `companion train --data` on `companion dataset --spec` of this file makes it.
#
# A broad task distribution for stronger models. One task per drawn fault. The paper's
# propeller 4 (PX4 motor 4) appears in no task, and tasks near the test faults are excluded, so
# F1* (70% on propeller 2) tests interpolation, F2* (60% on propeller 4) extrapolation.
name: broad-estimates
vehicle: hummingbird
fc: pd
setpoint_rate_hz: 20
seed: 0
trajectories: missions/training/random.yaml
estimates: [ideal, mocap, vision, vision]
random_tasks:
  count: 400
  seed: 5
  mixture:                       # weights of the fault families
    nominal: 0.05
    thrust_loss: 0.45
    attitude_bias: 0.25
    thrust_and_bias: 0.10
    wind: 0.15
  thrust_loss: {paper_propellers: [1, 2, 3], efficiency: [0.5, 1.0]}
  attitude_bias: {roll_rad: [-0.2, 0.2], pitch_rad: [-0.1, 0.1]}
  wind: {speed_m_s: [0.0, 3.0], gust_m_s: [0.0, 1.0]}
  onset: {probability: 0.3, onset_s: [1.0, 6.0], ramp_probability: 0.5, ramp_s: [0.5, 5.0]}
  exclude:                       # the held-out test faults and a band around them
    - {kind: thrust_loss, paper_propeller: 2, efficiency: 0.7, tolerance: 0.03}
    - {kind: attitude_bias, roll_rad: -0.14, tolerance: 0.02}
    - {kind: attitude_bias, roll_rad: -0.17, tolerance: 0.02}
    - {kind: attitude_bias, roll_rad: -0.05, tolerance: 0.02}
