# A waypoint 1,000 km north of home (issue 14: it passed the check).
name: far-away
start: [0, 0, -2]
segments:
  - {to: [1000000, 0, -2], speed_m_s: 5.0}
