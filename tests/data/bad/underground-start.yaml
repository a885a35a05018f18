# The start 3 m below home: NED z is down, so above home is negative z (issue 14).
name: underground-start
start: [0, 0, 3]
segments:
  - {to: [2, 0, 3], speed_m_s: 1.0}
