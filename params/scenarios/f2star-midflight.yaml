name: "F2*-at-4s"
description: "F2* switching on 4 s into the flight"
faults:
  - kind: thrust_loss
    paper_propeller: 4
    efficiency: 0.6
    onset_s: 4.0
