name: "F1*"
description: "The paper's test fault F1*: 70% of the commanded thrust on propeller 2 (PX4 motor 3)"
faults:
  - kind: thrust_loss
    paper_propeller: 2
    efficiency: 0.7
