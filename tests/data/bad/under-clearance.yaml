# 0.2 m above home: above the ground, under the minimum clearance (params/mission-limits.yaml).
name: under-clearance
takeoff_altitude_m: 1.0
start: [0, 0, -1]
segments:
  - {to: [2, 0, -0.2], speed_m_s: 0.5}
