# The tuning set: every variant's gains are chosen on these flights, with the same budget (the
# grid below), before any test scenario is flown. Training trajectories and training faults
# only: each fault here is a task of the training sets (params/datasets/), none is a test fault.
trajectories: missions/training/random.yaml   # random min-jerk paths and slaloms (unperturbed)
seed: 101                                      # draws the trajectories
flights_per_fault: 2
faults:
  - {family: thrust, faults: [{kind: thrust_loss, paper_propeller: 1, efficiency: 0.6}]}  # paper F1
  - {family: thrust, faults: [{kind: thrust_loss, paper_propeller: 2, efficiency: 0.8}]}  # paper F4
  - {family: bias, correct_z: false, faults: [{kind: attitude_bias, roll_rad: -0.12}]}    # a training bias
  - {family: wind, faults: [{kind: wind, north_m_s: 1.5, gust_m_s: 0.5, gust_period_s: 4.0, seed: 7}]}
grid:              # the calibration study's 48 points
  kp: [0.5, 1.0, 2.0, 3.0]
  ki: [0.1, 0.5, 1.0, 1.5]
  kd: [0.0, 0.25, 0.5]
runs: 1            # perturbed starts per tuning flight
