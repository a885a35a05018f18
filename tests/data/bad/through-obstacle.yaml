# The straight leg runs through the mission's own obstacle.
name: through-obstacle
start: [0, 0, -1]
segments:
  - {to: [6, 0, -1], speed_m_s: 1.0}
obstacles:
  - {center: [3, 0.1], radius_m: 0.4}
