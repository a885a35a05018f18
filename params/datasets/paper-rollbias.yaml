# The paper's experiment-style training set: five roll-command biases, a line at three speeds.
name: paper-rollbias
vehicle: hummingbird
fc: pd
setpoint_rate_hz: 20
seed: 0
trajectories: missions/training/paper-line.yaml
tasks:
  - {name: b-0.18, faults: [{kind: attitude_bias, roll_rad: -0.18}]}
  - {name: b-0.12, faults: [{kind: attitude_bias, roll_rad: -0.12}]}
  - {name: b-0.06, faults: [{kind: attitude_bias, roll_rad: -0.06}]}
  - {name: b+0.06, faults: [{kind: attitude_bias, roll_rad: 0.06}]}
  - {name: b+0.12, faults: [{kind: attitude_bias, roll_rad: 0.12}]}
