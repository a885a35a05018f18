name: prop4-ramp
description: "Propeller 4 losing thrust from 100% to 60% over 5 s"
faults:
  - kind: thrust_loss
    paper_propeller: 4
    efficiency: 0.6
    onset_s: 0.0
    ramp_s: 5.0
