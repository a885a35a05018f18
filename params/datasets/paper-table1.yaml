# The paper's Table I training set: four thrust faults and the fault-free vehicle, one task each.
# Propeller numbers are the paper's (docs/faults.md maps them onto PX4's quad-X).
name: paper-table1
vehicle: hummingbird
fc: pd
setpoint_rate_hz: 20
seed: 0
trajectories: missions/training/paper-goals.yaml
tasks:
  - {name: nominal, faults: []}
  - {name: F1, faults: [{kind: thrust_loss, paper_propeller: 1, efficiency: 0.6}]}
  - {name: F2, faults: [{kind: thrust_loss, paper_propeller: 1, efficiency: 0.8}]}
  - {name: F3, faults: [{kind: thrust_loss, paper_propeller: 2, efficiency: 0.6}]}
  - {name: F4, faults: [{kind: thrust_loss, paper_propeller: 2, efficiency: 0.8}]}
