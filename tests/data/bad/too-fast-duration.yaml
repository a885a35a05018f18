# 1,000 m in 12.5 ms: an implied 80 km/s (issue 14: it passed the check).
name: too-fast-duration
start: [0, 0, -2]
segments:
  - {to: [10, 0, -2], speed_m_s: 1.0}
  - {to: [10, 1000, -2], duration_s: 0.0125}
