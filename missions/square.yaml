# A 4 m square at 2 m altitude, 1 m/s between corners, a short hold at each corner.
name: square
frame: ned
takeoff_altitude_m: 2.0
start: [0.0, 0.0, -2.0]
segments:
  - {to: [4.0, 0.0, -2.0], speed_m_s: 1.0}
  - {hold_s: 0.5}
  - {to: [4.0, 4.0, -2.0], speed_m_s: 1.0}
  - {hold_s: 0.5}
  - {to: [0.0, 4.0, -2.0], speed_m_s: 1.0}
  - {hold_s: 0.5}
  - {to: [0.0, 0.0, -2.0], speed_m_s: 1.0}
end_action: land
