# A waypoint 0.5 m below home on an otherwise good mission.
name: underground-waypoint
start: [0, 0, -2]
segments:
  - {to: [2, 0, -2], speed_m_s: 1.0}
  - {to: [4, 0, 0.5], speed_m_s: 0.5}
