# Test scenarios of the evaluator and of the prediction report. None of them is used to train or
# tune anything: their faults are held out from every training set (params/datasets/).
scenarios:
  - name: "F1*-slalom"
    description: "70% thrust on the paper's propeller 2 (interpolation between F3 and F4)"
    mission: missions/paper-slalom.yaml
    faults: [{kind: thrust_loss, paper_propeller: 2, efficiency: 0.7}]
    family: thrust
  - name: "F2*-slalom"
    description: "60% thrust on the paper's propeller 4 (a rotor no training task touches)"
    mission: missions/paper-slalom.yaml
    faults: [{kind: thrust_loss, paper_propeller: 4, efficiency: 0.6}]
    family: thrust
  - name: "bias-0.14"
    description: "roll-command bias -0.14 rad at 0.5 m/s (the paper's first experiment)"
    mission: missions/line-0.5.yaml
    faults: [{kind: attitude_bias, roll_rad: -0.14}]
    family: bias
    correct_z: false
  - name: "bias-0.17"
    description: "roll-command bias -0.17 rad at 0.4 m/s"
    mission: missions/line-0.4.yaml
    faults: [{kind: attitude_bias, roll_rad: -0.17}]
    family: bias
    correct_z: false
  - name: "bias-0.05"
    description: "roll-command bias -0.05 rad at 0.3 m/s"
    mission: missions/line-0.3.yaml
    faults: [{kind: attitude_bias, roll_rad: -0.05}]
    family: bias
    correct_z: false
  - name: "F2*-at-4s"
    description: "F2* switching on 4 s into the slalom"
    mission: missions/paper-slalom.yaml
    faults: [{kind: thrust_loss, paper_propeller: 4, efficiency: 0.6, onset_s: 4.0}]
    family: thrust
  - name: "prop4-ramp"
    description: "the paper's propeller 4 losing thrust from 100% to 60% over 5 s"
    mission: missions/paper-slalom.yaml
    faults: [{kind: thrust_loss, paper_propeller: 4, efficiency: 0.6, ramp_s: 5.0}]
    family: thrust
  - name: "gusts"
    description: "2 m/s crosswind with 1 m/s RMS gusts"
    mission: missions/paper-slalom.yaml
    faults: [{kind: wind, east_m_s: 2.0, gust_m_s: 1.0, gust_period_s: 4.0, seed: 3}]
    family: wind
