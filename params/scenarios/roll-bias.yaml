name: bias-0.14
description: "The paper's first experiment: a -0.14 rad bias on the commanded roll angle"
faults:
  - kind: attitude_bias
    roll_rad: -0.14
