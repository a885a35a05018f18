name: "F2*"
description: "The paper's test fault F2*: 60% of the commanded thrust on propeller 4 (PX4 motor 4)"
faults:
  - kind: thrust_loss
    paper_propeller: 4
    efficiency: 0.6
