# The evaluator's test families as distributions: every fault drawn here is held out of the
# shipped models' training sets (a draw that counts as a training fault is drawn again), like the
# evaluator's test scenarios. Ten-second missions; each draw is flown by every variant from the
# same perturbed start, on both FC profiles. 5 families x 2 profiles x 100 draws = 1,000 runs per
# variant.
name: test-families
seed: 0
variants: [baseline, paper, no_predictor, best]
fc: [pd, px4]
draws: 100
starts: 1
batch: 10
diverged_cm: 50       # a run diverged if it ever left this corridor about the path (or blew up)
families:
  # F2*-like: the paper's propeller 4 (PX4 motor 4), which no training task touches
  # (extrapolation), at any strength, switching on at once or later, as a step or a ramp
  thrust-prop4:
    model_family: thrust
    missions: [missions/paper-slalom.yaml]
    faults:
      - kind: thrust_loss
        paper_propeller: 4
        efficiency: {uniform: [0.55, 0.8]}
        onset_s: {choice: [0.0, 0.0, 2.0, 4.0]}
        ramp_s: {choice: [0.0, 0.0, 2.0, 5.0]}
  # F1*-like: the paper's propeller 2 in the band the broad training set leaves out around 70 %
  # (paper-table1 trains 60 % and 80 % on it: interpolation)
  thrust-prop2:
    model_family: thrust
    missions: [missions/paper-slalom.yaml]
    faults:
      - kind: thrust_loss
        paper_propeller: 2
        efficiency: {uniform: [0.67, 0.73]}
        onset_s: {choice: [0.0, 0.0, 2.0, 4.0]}
  # the roll-command biases of the paper's experiments, in the bands left out of training around
  # -0.14 and -0.17 rad, and around -0.05 rad; z is not corrected (as the evaluator)
  bias-strong:
    model_family: bias
    missions: [missions/line-0.5.yaml]
    correct_z: false
    faults:
      - {kind: attitude_bias, roll_rad: {uniform: [-0.19, -0.12]}}
  bias-weak:
    model_family: bias
    missions: [missions/line-0.5.yaml]
    correct_z: false
    faults:
      - {kind: attitude_bias, roll_rad: {uniform: [-0.07, -0.03]}}
  # wind is not held out (the training sets cover 0-3 m/s with gusts, as the evaluator's `gusts`)
  wind:
    missions: [missions/paper-slalom.yaml]
    faults:
      - kind: wind
        north_m_s: {uniform: [-2.0, 2.0]}
        east_m_s: {uniform: [-2.0, 2.0]}
        gust_m_s: {uniform: [0.0, 1.0]}
        gust_period_s: {uniform: [2.0, 6.0]}
        seed: {integers: [0, 1000]}
