# The test families flown on estimates, as a vehicle delivers them (issue 12): every draw under
# a motion-capture room and a visual-inertial / RTK-grade estimate, each with an output delay
# drawn per draw (0 to 60 ms: the estimator's latency and the link's). Faults are held out of
# training as in test-families.yaml. 4 families x 2 FC profiles x 2 profiles x 65 draws = 1,040
# runs per variant; every variant flies each draw from the same start and the same estimate
# errors (paired). Deviations are measured on the true state.
name: estimates
seed: 12
variants: [baseline, no_predictor, best]
fc: [pd, px4]
estimates: [mocap, vision]
estimate_delay_s: {uniform: [0.0, 0.06]}
draws: 65
starts: 1
batch: 13
diverged_cm: 50
families:
  thrust-prop4:
    model_family: thrust
    missions: [missions/paper-slalom.yaml]
    faults:
      - kind: thrust_loss
        paper_propeller: 4
        efficiency: {uniform: [0.55, 0.8]}
        onset_s: {choice: [0.0, 0.0, 2.0, 4.0]}
        ramp_s: {choice: [0.0, 0.0, 2.0, 5.0]}
  thrust-prop2:
    model_family: thrust
    missions: [missions/paper-slalom.yaml]
    faults:
      - kind: thrust_loss
        paper_propeller: 2
        efficiency: {uniform: [0.67, 0.73]}
        onset_s: {choice: [0.0, 0.0, 2.0, 4.0]}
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
