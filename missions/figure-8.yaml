# A figure-8 (two 1.5 m loops crossing at the start) at 2 m altitude, about 0.8 m/s.
# The path crosses itself: the Tracker searches the closest point around its progress.
name: figure-8
frame: ned
takeoff_altitude_m: 2.0
start: [0.0, 0.0, -2.0]
segments:
  - {to: [1.5, 1.5, -2.0], speed_m_s: 0.8}
  - {to: [3.0, 0.0, -2.0], speed_m_s: 0.8}
  - {to: [1.5, -1.5, -2.0], speed_m_s: 0.8}
  - {to: [0.0, 0.0, -2.0], speed_m_s: 0.8}
  - {to: [-1.5, 1.5, -2.0], speed_m_s: 0.8}
  - {to: [-3.0, 0.0, -2.0], speed_m_s: 0.8}
  - {to: [-1.5, -1.5, -2.0], speed_m_s: 0.8}
  - {to: [0.0, 0.0, -2.0], speed_m_s: 0.8}
end_action: land
